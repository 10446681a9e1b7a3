"""One exception family, so the command line can print a clear one-line message for any bad input."""


class DiffproxyError(Exception):
    """Base of every error the user can cause (bad parameters, files, graphs, checkpoints)."""


class ParamError(DiffproxyError, ValueError):
    """A parameter is unknown, of the wrong kind, or out of range."""


class ResolutionError(DiffproxyError, ValueError):
    """A resolution is not a positive, sensible image size."""


class DatasetError(DiffproxyError):
    """A dataset directory is missing, corrupt, or belongs to another generator or fingerprint."""


class CheckpointError(DiffproxyError):
    """A checkpoint is missing, truncated, foreign, or does not match the generator."""


class GraphError(DiffproxyError, ValueError):
    """A material graph is malformed; the message names the node and field at fault."""


class ImageError(DiffproxyError):
    """An image file cannot be read or has an unusable shape."""
