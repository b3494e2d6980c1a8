"""dataflow: a runtime for graphs of time-stamped components (record, replay, process).

What a component author needs is re-exported here; the rest of the package is the runtime.
"""

from .component import Component, Input, Inputs, Output
from .message import Message
from .params import AllowNonFinite, InputFile, MustExist, ParamError
from .sample import Sample

__all__ = ["Component", "Input", "Inputs", "Output", "Message", "Sample", "ParamError",
           "InputFile", "MustExist", "AllowNonFinite", "read_topic",
           "__version__"]

__version__ = "0.1.0"


def read_topic(path, topic: str):
    """Every sample of ``topic`` in the MCAP log at ``path``, decoded, in time order."""
    from .log import read_topic as _read
    return _read(path, topic)
