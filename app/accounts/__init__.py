"""People in the system: users and roles, passwords, API tokens, browser sessions, sign-in links.

``docs/security.md`` says what each piece does and why. :class:`AccountService` is what the web
layer and the CLI call; the store keeps only hashes.
"""

from app.accounts.service import AccountService, BadCredentials, SignIn, check_username
from app.accounts.throttle import Limit, LoginThrottle, Throttled
from app.accounts.work import Busy, PasswordWork

__all__ = [
    "AccountService",
    "BadCredentials",
    "Busy",
    "Limit",
    "LoginThrottle",
    "PasswordWork",
    "SignIn",
    "Throttled",
    "check_username",
]
