"""Storage: the database, its schema and migrations, and the one writer. SQL only.

``docs/storage.md`` describes the schema, the durability rules and the measurements. Building
learners, resuming sessions, model files, export formats and retraining are the application
layer's (``app.sessions``); ``import app.store`` loads no torch.
"""

from app.store.accounts import AccountError, Accounts, TokenInfo, User, WebSession
from app.store.database import DEFAULT_URL, Database, open_database
from app.store.errors import (
    IncompatibleDatabase,
    InvalidSpec,
    SessionNotFound,
    StepNotFound,
    StepNotRun,
    StorageUnavailable,
    StoreError,
)
from app.store.records import Observation, Pending, PendingLike, SessionInfo
from app.store.repository import Store

__all__ = [
    "DEFAULT_URL",
    "AccountError",
    "Accounts",
    "Database",
    "IncompatibleDatabase",
    "InvalidSpec",
    "Observation",
    "Pending",
    "PendingLike",
    "SessionInfo",
    "SessionNotFound",
    "StepNotFound",
    "StepNotRun",
    "StorageUnavailable",
    "Store",
    "StoreError",
    "TokenInfo",
    "User",
    "WebSession",
    "open_database",
]
