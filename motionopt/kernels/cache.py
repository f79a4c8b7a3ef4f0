"""Placeholder: compile-cache handling (filled in below)."""


def ensure_compiled() -> None:
    return None
