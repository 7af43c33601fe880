"""Talk to the ILC trial server from Python: the wire format of proto/README.md, a plant loop
and the client's queries.

    import ilc
    for trial in ilc.Plant("x", connect="tcp/127.0.0.1:7447"):
        trial.report(drive(trial.u))

    ilc.status(connect="tcp/127.0.0.1:7447")
    h = ilc.history("x", connect="tcp/127.0.0.1:7447"); h.iteration, h.e_rms
"""

from .client import PRESETS, Client, HistoryTable, chirp, create_axis, history, preset, signals, status
from .errors import Denied, IlcError, LinkError, NoReply, NotOwner, ServerError, UnexpectedReply, UnsafeInput
from .keys import DEFAULT_NAMESPACE, Keys, validate_axis_id, validate_task_name
from .link import Link
from .messages import *  # noqa: F401,F403 - every wire type is part of the API
from .messages import decode, encode, y_hash
from .plant import Plant, Trial
from .reference import samples as reference_samples
from .wire import (
    MAGIC,
    MAX_AXIS_ID_LEN,
    MAX_DRIVE_MESSAGE_LEN,
    MAX_HISTORY_RECORDS,
    MAX_MESSAGE_BYTES,
    MAX_SAMPLES,
    PROTOCOL_VERSION,
    WireError,
)

__version__ = "0.1.0"
