"""Stage 2 of the data flow: DVS events -> 40 ms binary frames (:mod:`.binning`) and the region of
interest that the Andpool sees (:mod:`.roi`). ``bin_events`` and ``n_frames`` are the public framing
API (``neuromap.frames.bin_events(events, sensor_size, window_us=40_000)``)."""
from neuromap.frames.binning import bin_events, n_frames  # noqa: F401
