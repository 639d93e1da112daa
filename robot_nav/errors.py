"""Error types shared by all rooms. The CLI turns any `RobotNavError` into a one-line message and exit 2."""


class RobotNavError(Exception):
    """Base class of every error robot_nav raises on bad input (not on internal bugs)."""


class ConfigError(RobotNavError, ValueError):
    """A config value or CLI flag is invalid."""


class URDFError(RobotNavError):
    """A URDF cannot be used as a differential-drive robot (unparsable, no wheels, unknown joint/frame)."""


class SceneError(RobotNavError):
    """A scene spec is malformed or cannot be built; the message names the offending field."""


class EpisodeError(RobotNavError):
    """An episode file or episode record is malformed."""


class CheckpointError(RobotNavError):
    """A model checkpoint is missing, truncated, of the wrong shape, or not loadable with weights_only."""
