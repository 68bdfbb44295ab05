"""Storage: the database, its schema and migrations, durable writes, resume, export, retraining.

``docs/storage.md`` describes the schema, the durability rules and the measurements.
"""

from app.store.database import DEFAULT_URL, Database, open_database
from app.store.errors import IncompatibleDatabase, InvalidSpec, SessionNotFound, StoreError
from app.store.pretrained import load_model, save_model
from app.store.repository import SessionInfo, SessionSpec, StepRow, Store
from app.store.resume import build_interaction, resume_interaction, save_checkpoint, start_session

__all__ = [
    "DEFAULT_URL",
    "Database",
    "IncompatibleDatabase",
    "InvalidSpec",
    "SessionInfo",
    "SessionNotFound",
    "SessionSpec",
    "StepRow",
    "Store",
    "StoreError",
    "build_interaction",
    "load_model",
    "open_database",
    "resume_interaction",
    "save_checkpoint",
    "save_model",
    "start_session",
]
