"""Lazy imports of optional heavy extras, each failing with a message that says how to install it."""

from __future__ import annotations

from typing import Any

from robot_nav.errors import ConfigError


def import_ray() -> Any:
    """The `ray` module (`--backend ray` of eval / collect), or a ConfigError naming the optional extra."""
    try:
        import ray
    except ImportError as exc:
        raise ConfigError(
            f"--backend ray needs Ray, which is not installed ({exc}): pip install 'robot_nav[ray]' "
            "(or pip install 'ray[default]>=2.40')"
        ) from None
    return ray
