"""The digital twin of the ESA plate testbed.

``EsaTestbed.default(seed=...)`` builds the twin; ``.open_loop(u)`` and
``.closed_loop(controller, r, alpha)`` run 2 kHz experiments whose recordings can be written
to disk chunk by chunk (``read_recording`` reads what exists).
"""

from .noise import NoiseLevels
from .plant import DiscretePlant, truth_plant
from .recording import Recording, RecordingWriter, TwinRecording, read_recording
from .simulate import LinearController
from .twin import EsaTestbed, linear_controller, perturb_parameters

__all__ = [
    "DiscretePlant", "EsaTestbed", "LinearController", "NoiseLevels", "Recording",
    "RecordingWriter", "TwinRecording", "linear_controller", "perturb_parameters", "read_recording", "truth_plant",
]
