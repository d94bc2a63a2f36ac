"""The project's exception hierarchy: one root, specific subclasses that also inherit built-ins."""


class TelerehabError(Exception):
    """Root of every error this package raises on purpose."""


class ConfigError(TelerehabError, ValueError):
    """A configuration file or object is missing, malformed or out of range."""


class SceneError(TelerehabError, ValueError):
    """A MuJoCo scene cannot be loaded or lacks a required element."""


class ModelMismatchError(TelerehabError, ValueError):
    """The controller's dynamics model does not match the simulated robot."""


class MessageError(TelerehabError, ValueError):
    """A link message cannot be decoded or fails validation."""


class DatasetError(TelerehabError, ValueError):
    """A recorded dataset or episode file is corrupt, truncated or inconsistent."""


class ModelFileError(TelerehabError, ValueError):
    """A learned-model file is corrupt, of the wrong version or fails validation."""


class SafetyError(TelerehabError, RuntimeError):
    """The slave cannot be kept safe and has stopped."""


class LinkTimeoutError(TelerehabError, TimeoutError):
    """A peer did not answer within the allowed time."""


class TransportError(TelerehabError, ConnectionError):
    """A link transport cannot be opened or used (endpoint not bound, session closed, ...)."""


class CertificateError(ConfigError):
    """A secure link's CA, certificate or key is missing, unreadable or wrong for this side."""
