"""Frequency responses with uncertainty from time-domain records (``frdsynth identify``).

Records (:mod:`.records`, :mod:`.iddata`) -> per experiment a periodic (:mod:`.periodic`) or Welch
(:mod:`.welch`) estimate -> one FRD with ``std`` (:mod:`.estimate`).
"""

from .estimate import ChannelEstimate, Identification, IdentifySettings, identify
from .record import Record, SignalNames
from .records import read_records

__all__ = ["ChannelEstimate", "Identification", "IdentifySettings", "Record", "SignalNames", "identify",
           "read_records"]
