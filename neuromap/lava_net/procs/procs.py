r"""Every Lava ``Process`` and ``ProcessModel`` of neuromap, in one module.

Lava's compiler executes every ``.py`` file in the folder of a Process class, once per module of
the package, for every process it compiles (measured: 4 files here meant 20 executions per
process and ~0.4 s per network), so the processes live in this single file, which is why it is
over 400 lines; neuromap's networks skip that search altogether (:func:`sim_config`).

Lava plumbing: the model semantics of the float neurons and of Algorithm 1 are
:mod:`neuromap.snn.model`'s, called from the ProcessModels below. Models whose code is the same in
float and fixed point are one class tagged for both (``@tag("floating_pt", "fixed_pt")``: Lava's
``RunConfig`` selects a model whose tag list contains the requested tag).

**Input and output**: a streaming frame source, a bit unpacker and a spike sink.

``FrameSource`` sends frame k at Lava time step k + 1 (Lava counts steps from 1) and, on a second
port, the leg label of that frame (0 = none). Frames come from an array (a ``np.memmap`` works)
or from any iterable yielding one frame per step (e.g. a generator that bins events lazily), so a
recording is never materialised as a whole. After the last frame it sends empty frames.
``PackedFrameSource`` sends each frame as ``np.packbits`` of its flat bits (1 bit per pixel in
``uint8``), which is what makes 600x600 frames cheap to move between Lava processes;
``BitUnpack`` turns such a message back into the binary image (for Lava's own connections).

``SpikeSink`` records its input of every step, streamed into an ``.npy`` file (or, for small
tests, into its ``data`` Var).

**Andpool and Orpool as logic** (the CMOS-logic reading of the paper's Andpool).

For a binary image :math:`I\in\{0,1\}^{H\times W}` and block b (non-overlapping, stride b, a
ragged border dropped), exactly :func:`neuromap.pooling.andpool` / :func:`~neuromap.pooling.orpool`:

.. math::

    \mathrm{AndPool}_{b,k}(I)[i,j] = \Big[\sum_{u,v<b} I[bi+u,\,bj+v] \ge k\Big], \qquad
    \mathrm{OrPool}_b(I)[i,j] = \bigvee_{u,v<b} I[bi+u,\,bj+v]

with ``threshold`` k (:func:`neuromap.pooling.and_threshold`; None or :math:`b^2`: the paper's AND
:math:`\bigwedge_{u,v<b} I[bi+u,\,bj+v]`), computed in the same time step the image arrives (no delay). Input: the image ``in_shape``
(``bool``/0-1), or with ``packed=True`` its ``np.packbits`` (``uint8``, from
``PackedFrameSource``). Output: the pooled image ``(H//b, W//b)``, or flat ``((H//b)*(W//b),)``
with ``flat=True`` (ready for ``Dense``). With ``latch=True`` each step sends the image pooled in
the step before (zeros in the first) and then pools the one arriving: a register after the logic,
one step of delay, so that the process after it gets its input at the start of the step instead of
waiting for the pooling (the float pipeline: :func:`neuromap.snn.lava_float.float_snn`).

The same operation as neurons (one neuron per block, unit weights, threshold just under k for
AND, just over 0 for OR) is built from Lava's own ``Sparse`` and ``LIF`` in
:func:`neuromap.snn.lava_float.pool` (``realization="neurons"``).

**Neurons**: the paper's conductance LIF, and Loihi's CUBA LIF with a refractory period.

``CondLIF`` (``floating_pt``) runs :func:`neuromap.snn.model.neuron_step` (the one definition of
the neuron, equations in :mod:`neuromap.snn.model`) on its own Vars, with the drive :math:`a[k]`
arriving on ``a_in`` (the synaptic sum :math:`W s` of the frame this step stands for).
``DenseCondLIF`` is ``Dense`` and ``CondLIF`` in one process (its ``s_in`` takes the binary input;
Dense's buffered sum, or with ``delay=False`` the sum of this step's input).

``RefractoryLIF`` extends Lava's ``LIF`` (current-based, Loihi's neuron) with Loihi's refractory
delay. ``fixed_pt`` extends Lava's bit-accurate ``PyLifModelBitAcc`` (24-bit u and v, 12-bit
decays, ``u <- u (4096 - du - 1) >> 12 + (a_in << 6)``, ``v <- v (4096 - dv) >> 12 + u + bias``,
spike iff ``v > vth << 6``, ``v <- 0``); ``floating_pt`` extends Lava's float LIF (``u <- u (1 -
du) + a``, ``v <- v (1 - dv) + u + bias``, spike iff ``v > vth``). In both, during the
``refractory_period`` steps after a spike ``v`` is held at 0 while ``u`` keeps integrating (as
Loihi does), so the earliest next spike is ``refractory_period + 1`` steps later. With
``reset_current=True`` (the model's ``reset_conductance``, :mod:`neuromap.loihi.cuba`; not a
Loihi 1 feature) ``u`` is set to 0 at a spike and held at 0 during those steps (their input is
dropped), as the reference's g.

Each neuron also sends its state every step on trace ports (``v_out``, ``g_out`` for ``CondLIF``;
``u_out``, ``v_out`` for ``RefractoryLIF``). neuromap records them, the spikes and the logic
Andpool's output in the process that computes them (``SelfRecording``: ``proc.record(port,
path, dtype, steps)``, the rows go into an ``.npy`` file in blocks), not with a sink process: each Lava
process costs a handshake with the runtime every step, and a separate recorder was measured to cost
~0.4x of the whole pipeline's time. ``SpikeSink`` remains for ports of Lava's own processes.
Reading a ``Monitor`` back goes through Lava's Var channels one value per message. Unconnected,
the trace ports cost nothing.

Both take ``start``: the neuron stays idle (state untouched, no spikes) for the first ``start``
Lava steps, the time the pipeline in front of it needs to deliver the first frame (Lava's
``Dense`` and ``Sparse`` send on step t what they received on step t - 1). This keeps a carried-over
state exact when a run continues a previous one.

**Learning** inside the network: Algorithm 1 as a plastic connection (float), and a Loihi-style
learning neuron whose third factor is the leg label (fixed point, for Lava's learning engine).

``Alg1Dense`` (``floating_pt``) is a dense connection ``a = W s`` (sent one step later, like
Lava's ``Dense``) that also receives the leg label L of the frame on ``label_in`` and then applies
the paper's Algorithm 1 to its own weights with :func:`neuromap.snn.model.alg1_update` (after
the drive of that frame was computed with the old weights), at training time
:math:`t = (k_0 + k)\,\Delta t` (k the frame index, :math:`k_0` = ``step0``).

``LabelLIF`` (``fixed_pt``) is Lava's ``LearningLIF`` (Loihi's integer CUBA neuron with the
learning ports) plus the refractory delay of ``RefractoryLIF``.
Its third-factor input is the leg label L of the frame that the plastic ``LearningDense`` in
front of it receives in the same step (1..n, 0 = none). It sends the learning engine, every step,
``y2[j] = round(Y_p e^{-\alpha t})`` and ``y3[j] = round(Y_m e^{-\beta t})`` for j = L - 1 and 0
for the others (7-bit traces, ``Y_p, Y_m <= 127``; t = (k0 + k) dt), and a back-propagating
spike on ``s_out_bap`` for that neuron. The weight rule of the connection, in Lava's rule language (third factor in y2, y3),

    dw = C_p * x0 * y2 + C_m * x0 * y3 - C_m * u0 * y3

is then Algorithm 1 with p and m quantized to 7 bits of their decay and the constants ``C_p``,
``C_m`` to Loihi's mantissa/exponent form (see :mod:`neuromap.snn.lava_fixed`).
"""
from __future__ import annotations

import neuromap._compat  # noqa: F401  (before lava)

import os
import typing as ty

import numpy as np
from lava.magma.core.decorator import implements, requires, tag
from lava.magma.core.model.py.connection import LearningConnectionModelBitApproximate
from lava.magma.core.model.py.model import PyLoihiProcessModel
from lava.magma.core.model.py.neuron import LearningNeuronModelFixed
from lava.magma.core.model.py.ports import PyInPort, PyOutPort
from lava.magma.core.model.py.type import LavaPyType
from lava.magma.core.process.ports.ports import InPort, OutPort
from lava.magma.core.process.process import AbstractProcess
from lava.magma.core.process.variable import Var
from lava.magma.core.resources import CPU
from lava.magma.core.sync.protocols.loihi_protocol import LoihiProtocol
from lava.proc.dense.models import AbstractPyDenseModelBitAcc, PyLearningDenseModelBitApproximate
from lava.proc.dense.process import LearningDense
from lava.proc.lif.models import AbstractPyLifModelFixed, AbstractPyLifModelFloat, PyLifModelBitAcc
from lava.proc.lif.process import LIF, LearningLIF

from neuromap.loihi.cond_fixed import CondFixedParams, cond_step
from neuromap.pooling import count_blocks, pool_packed, pool_rows_first
from neuromap.snn.model import Alg1Params, CondLIFParams, alg1_update, neuron_step


# =============================================================================================
# Input and output
# =============================================================================================

def sim_config(tag: str, net, exceptions: ty.Optional[dict] = None):
    """Lava's ``Loihi2SimCfg(select_tag=tag, exception_proc_model_map=exceptions)`` for the network
    that contains process ``net``, with the model of each of neuromap's processes in it chosen up
    front, by the config's own ``select`` among the models of this module that implement it (all
    that Lava's compiler can find: this is the only module in its folder).

    Without this, the compiler searches for every process's models by executing each file of the
    process's folder again, twice (the folder is listed once for the file and once for its
    package); when Python writes no bytecode (``PYTHONDONTWRITEBYTECODE``, as on the benchmark
    machine) each execution compiles this file from source: measured 0.047 s of a 0.050 s compile
    (CPU) for the pipeline's network. The compiler skips the search for a process that is a key of
    the map (Lava keys its own exceptions by class, which does not skip it)."""
    import sys

    from lava.magma.compiler.compiler_graphs import ProcGroupDiGraphs, find_processes
    from lava.magma.core.run_configs import Loihi2SimCfg

    cfg = Loihi2SimCfg(select_tag=tag, exception_proc_model_map=dict(exceptions or {}))
    here = sys.modules[__name__]
    for proc in find_processes(net):
        if type(proc).__module__ == __name__ and type(proc) not in cfg.exception_proc_model_map:
            cfg.exception_proc_model_map[proc] = cfg.select(
                proc, ProcGroupDiGraphs._find_proc_models_in_module(proc, here))
    return cfg


def _packed_size(shape: ty.Tuple[int, ...]) -> int:
    """Bytes of a packed binary frame of ``shape``."""
    return (int(np.prod(shape)) + 7) // 8


class FrameSource(AbstractProcess):
    """Stream binary frames (and leg labels) into a network, one frame per time step.

    Parameters
    ----------
    shape : shape of one frame (e.g. ``(3600,)`` or ``(600, 600)``).
    frames : array ``(T, *shape)`` or an iterable of frames (anything reshapeable to ``shape``).
    num_frames : how many frames to send (defaults to ``len(frames)``); afterwards empty frames.
    labels : optional ``(T,)`` ints, sent on ``label_out`` (0 = none).
    gate_labels : send label 0 on frames with no lit pixel (Algorithm 1 only learns on lit frames).
    label_width : the label port's size; the label is repeated (e.g. 6 for a learning neuron's
        third-factor port, which expects one value per neuron).
    """

    def __init__(self, *, shape: ty.Tuple[int, ...], frames, num_frames: ty.Optional[int] = None,
                 labels: ty.Optional[np.ndarray] = None, gate_labels: bool = False, label_width: int = 1,
                 name: ty.Optional[str] = None) -> None:
        packed = self._PACKED
        if num_frames is None:
            num_frames = len(frames)
        shape = tuple(int(s) for s in shape)
        super().__init__(shape=shape, frames=frames, num_frames=int(num_frames), labels=labels,
                         packed=bool(packed), gate_labels=bool(gate_labels), label_width=int(label_width),
                         name=name)
        self.s_out = OutPort(shape=(_packed_size(shape),) if packed else shape)
        self.label_out = OutPort(shape=(int(label_width),))
        self.sent = Var(shape=(1,), init=0)

    _PACKED = False


class _AbstractFrameSourceModel(PyLoihiProcessModel):
    s_out = None
    label_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=8)
    sent: np.ndarray = LavaPyType(np.ndarray, np.int64)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._shape = proc_params["shape"]
        self._n = proc_params["num_frames"]
        self._labels = proc_params["labels"]
        self._packed = proc_params["packed"]
        self._gate = proc_params["gate_labels"]
        self._lw = proc_params["label_width"]
        self._frames = proc_params["frames"]
        self._iter = None
        self._empty = np.zeros(self._shape, dtype=bool)
        self._no_label = np.zeros(self._lw, dtype=np.int32)  # sent when there is no label (not altered)

    def _next_frame(self, k: int) -> np.ndarray:
        if k >= self._n:
            return self._empty
        if self._iter is None:
            self._iter = iter(self._frames)
        try:
            f = next(self._iter)
        except StopIteration:
            raise ValueError(f"FrameSource: frame source ended after {k} of {self._n} frames") from None
        f = np.asarray(f)
        if f.size != self._empty.size:
            raise ValueError(f"FrameSource: frame {k} has {f.size} pixels, expected {self._empty.size}")
        return f.reshape(self._shape).astype(bool, copy=False)

    def run_spk(self) -> None:
        k = self.time_step - 1
        f = self._next_frame(k)
        self.s_out.send(np.packbits(f.reshape(-1)) if self._packed else f)
        lab = 0
        if self._labels is not None and k < self._n:
            lab = int(self._labels[k])
            if self._gate and not f.any():
                lab = 0
        self.label_out.send(np.full(self._lw, lab, dtype=np.int32) if lab else self._no_label)
        self.sent[0] = min(k + 1, self._n)


@implements(proc=FrameSource, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt", "fixed_pt")
class PyFrameSourceModel(_AbstractFrameSourceModel):
    """Both tags: bits as ``bool`` (binary spikes are the same in float and fixed point)."""
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, bool, precision=1)


class PackedFrameSource(FrameSource):
    """``FrameSource`` that sends ``np.packbits`` of each flat frame (``uint8`` messages of
    ``_packed_size(shape)`` bytes: 45,000 for a 600x600 frame instead of 360,000)."""

    _PACKED = True


class _AbstractPackedSourceModel(_AbstractFrameSourceModel):
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.uint8, precision=8)


@implements(proc=PackedFrameSource, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt", "fixed_pt")
class PyPackedFrameSourceModel(_AbstractPackedSourceModel):
    """Both tags: packed ``uint8`` bytes."""


class BitUnpack(AbstractProcess):
    """Packed bits (``uint8``, ``_packed_size(shape)``) -> binary image of ``shape``, same step.

    ``out_shape`` lets the image leave in another layout with the same number of pixels (e.g.
    ``(H, W, 1)`` for Lava's ``Conv``)."""

    def __init__(self, *, shape: ty.Tuple[int, ...], out_shape: ty.Optional[ty.Tuple[int, ...]] = None,
                 name: ty.Optional[str] = None) -> None:
        shape = tuple(int(s) for s in shape)
        out_shape = tuple(int(s) for s in (out_shape or shape))
        if int(np.prod(out_shape)) != int(np.prod(shape)):
            raise ValueError(f"BitUnpack: out_shape {out_shape} does not hold {shape}")
        super().__init__(shape=shape, out_shape=out_shape, name=name)
        self.s_in = InPort(shape=(_packed_size(shape),))
        self.s_out = OutPort(shape=out_shape)


class _AbstractBitUnpackModel(PyLoihiProcessModel):
    s_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.uint8, precision=8)
    s_out = None

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._n = int(np.prod(proc_params["shape"]))
        self._out_shape = proc_params["out_shape"]

    def run_spk(self) -> None:
        b = np.asarray(self.s_in.recv()).astype(np.uint8)
        self.s_out.send(np.unpackbits(b, count=self._n).reshape(self._out_shape))


@implements(proc=BitUnpack, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt", "fixed_pt")
class PyBitUnpackModel(_AbstractBitUnpackModel):
    """Both tags: the unpacked bits as ``int8`` 0/1."""
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int8, precision=1)


class SpikeSink(AbstractProcess):
    """Record a port every step: row ``time_step - 1`` of ``shape``.

    With ``path`` (recommended) the rows stream into an ``.npy`` file (``np.memmap``, shape
    ``(buffer,) + shape``, ``dtype``): nothing accumulates in memory and nothing is read back
    through Lava's Var channels, which move arrays one value per message (measured: ~0.1 ms per
    value, i.e. minutes for a recording's worth of I10 frames). Without ``path`` the rows go to
    the Var ``data`` (``shape + (buffer,)``, ``int8``), read with ``data.get()``."""

    def __init__(self, *, shape: ty.Tuple[int, ...], buffer: int, path: ty.Optional[str] = None,
                 dtype: str = "int8", name: ty.Optional[str] = None) -> None:
        shape = tuple(int(s) for s in shape)
        super().__init__(shape=shape, buffer=int(buffer), path=None if path is None else str(path),
                         dtype=str(dtype), name=name)
        self.a_in = InPort(shape=shape)
        dshape = (1,) if path is not None else shape + (int(buffer),)
        self.data = Var(shape=dshape, init=np.zeros(dshape, dtype=np.int8))


def stored(x, dtype) -> np.ndarray:
    """A step's value as a recording file of ``dtype`` keeps it: ``int8`` files hold ``value != 0``
    (spikes, lit pixels), any other dtype the value itself."""
    x = np.asarray(x)
    return (x != 0) if dtype == np.int8 and x.dtype != bool else x


class _AbstractSpikeSinkModel(PyLoihiProcessModel):
    a_in = None
    data: np.ndarray = LavaPyType(np.ndarray, np.int8, precision=1)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._path = proc_params["path"]
        self._n = proc_params["buffer"]
        self._dtype = np.dtype(proc_params["dtype"])
        self._mm = None
        if self._path is not None:
            self._mm = np.lib.format.open_memmap(self._path, mode="w+", dtype=self._dtype,
                                                 shape=(self._n,) + tuple(proc_params["shape"]))

    def run_spk(self) -> None:
        x = np.asarray(self.a_in.recv())
        k = self.time_step - 1
        if k >= self._n:
            return
        if self._mm is not None:
            self._mm[k] = stored(x, self._dtype)
            if k == self._n - 1:
                self._mm.flush()
        else:
            self.data[..., k] = x != 0


@implements(proc=SpikeSink, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PySpikeSinkModelFloat(_AbstractSpikeSinkModel):
    a_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)


@implements(proc=SpikeSink, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PySpikeSinkModelFixed(_AbstractSpikeSinkModel):
    a_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)


# ---------------------------------------------------------------------------------------------
# Recording in the process that computes the data (no sink process)

class SelfRecording:
    """Process mixin: ``proc.record(port, path, dtype, steps)`` makes the process's own model
    record what it sends on its out-port ``port`` every step into an ``.npy`` file (shape
    ``(steps,) + port shape``, row ``time_step - 1``), the way ``SpikeSink`` records, but without a
    sink process: every Lava process costs a handshake with the runtime each step, and a recording
    process was measured to cost about as much as the network it records
    (``benchmarks/test_bench_lava_floor.py``). Call before the network is compiled; the port need
    not be connected. ``dtype`` ``int8`` stores ``value != 0``.

    The rows are buffered in the model and written in blocks (:class:`_PortRecording`); the file
    holds every row written so far at the last step (``steps``) and, with ``flush_every`` = T > 0,
    also at the end of time steps ``flush_offset + i T`` (i >= 1: where a network that runs in
    several ``run`` calls is read between them). ``path + ".rows"`` holds the number of rows in
    the file (int64), so a reader can refuse rows that were never written
    (:meth:`neuromap.snn.lava_float.Recorder.read`)."""

    def record(self, port: str, path, dtype: str = "int8", steps: int = 0, flush_every: int = 0,
               flush_offset: int = 0) -> None:
        p = getattr(self, port, None)
        if not isinstance(p, OutPort):
            raise ValueError(f"{type(self).__name__}: no out-port {port!r} to record")
        spec = dict(self.proc_params.get("record") or {})
        spec[port] = (str(path), str(np.dtype(dtype)), tuple(int(x) for x in p.shape))
        self.proc_params.overwrite("record", spec)
        self.proc_params.overwrite("record_steps", int(steps))
        self.proc_params.overwrite("record_flush", (int(flush_every), int(flush_offset)))


class _PortRecording:
    """One recorded port: the ``.npy`` file (header and full size written at creation, as
    ``np.lib.format.open_memmap`` makes it) and an in-memory block of rows, written into the file
    with ``pwrite`` when the block is full or at a flush point, after which ``path + ".rows"`` says
    how many rows the file holds. Measured per row of 3600 ``int8`` (the I10 frame), CPU time:
    ~2 us buffered against ~5 us (15 us wall) for a row written into a fresh memmap, which takes
    a page fault of the file on every new page (ext4)."""

    BLOCK_BYTES = 1 << 18  # 256 KiB per block: 72 I10 rows, thousands of trace rows

    def __init__(self, path: str, dtype: str, shape: ty.Tuple[int, ...], n: int) -> None:
        dt = np.dtype(dtype)
        mm = np.lib.format.open_memmap(path, mode="w+", dtype=dt, shape=(n,) + tuple(shape))
        self.offset = mm.offset
        del mm
        self.n = n
        self.row_bytes = dt.itemsize * int(np.prod(shape, dtype=np.int64))
        rows = max(1, min(n, self.BLOCK_BYTES // max(1, self.row_bytes)))
        self.buf = np.zeros((rows,) + tuple(shape), dtype=dt)
        self.first = 0  # first row not yet in the file
        self.next = 0   # next row to arrive
        self.fd = os.open(path, os.O_WRONLY)
        self.rows_fd = os.open(path + ".rows", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        self._count()

    def _count(self) -> None:
        os.pwrite(self.rows_fd, np.int64(self.first).tobytes(), 0)

    def write(self, k: int, x, flush: bool) -> None:
        """Row ``k`` (rows arrive in order, k = 0, 1, ..., n - 1); ``flush``: into the file now.
        The files are closed after row n - 1."""
        self.buf[k - self.first] = stored(x, self.buf.dtype)
        self.next = k + 1
        if flush or self.next - self.first == len(self.buf) or self.next == self.n:
            self.flush()
        if self.next == self.n:
            self.close()

    def flush(self) -> None:
        """Write the buffered rows into the file, then their count into ``.rows``."""
        if self.fd is None or self.next == self.first:
            return
        data = memoryview(self.buf[: self.next - self.first].reshape(-1).view(np.uint8))
        pos = self.offset + self.first * self.row_bytes
        while len(data):
            done = os.pwrite(self.fd, data, pos)
            data, pos = data[done:], pos + done
        self.first = self.next
        self._count()

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            os.close(self.rows_fd)
            self.fd = self.rows_fd = None


class _RecordingModel:
    """Model mixin for :class:`SelfRecording` processes: ``self._send(port, x)`` sends and records;
    a ``stop`` or ``pause`` of the runtime writes the buffered rows into the files first."""

    _rec = None

    def _open_recording(self) -> None:
        """Create the recording files (at the first step: a model's ``__init__`` runs before the
        runtime knows it is wanted)."""
        params = self.proc_params
        n = int(params.get("record_steps", 0) or 0)
        self._rec_n = n
        self._rec_flush = tuple(params.get("record_flush") or (0, 0))
        self._rec = {name: _PortRecording(path, dt, shape, n)
                     for name, (path, dt, shape) in (params.get("record") or {}).items()}

    def _send(self, port: str, x) -> None:
        getattr(self, port).send(x)
        if self._rec is None:
            self._open_recording()
        r = self._rec.get(port)
        if r is None:
            return
        k = self.time_step - 1
        if k < self._rec_n:
            every, off = self._rec_flush
            r.write(k, x, every > 0 and k + 1 > off and (k + 1 - off) % every == 0)

    def _flush_recording(self) -> None:
        for r in (self._rec or {}).values():
            r.flush()

    def _stop(self):
        self._flush_recording()
        super()._stop()

    def _pause(self):
        self._flush_recording()
        super()._pause()


# =============================================================================================
# Andpool and Orpool as logic
# =============================================================================================

class _BlockPool(SelfRecording, AbstractProcess):
    def __init__(self, *, in_shape: ty.Tuple[int, int], block: int, packed: bool = False,
                 flat: bool = False, threshold: ty.Optional[int] = None, latch: bool = False,
                 name: ty.Optional[str] = None) -> None:
        H, W = (int(s) for s in in_shape)
        b = int(block)
        if b < 1 or H < b or W < b:
            raise ValueError(f"{type(self).__name__}: block {b} does not fit an image of {H}x{W}")
        k = b * b if threshold is None else int(threshold)
        if not 1 <= k <= b * b or (k != b * b and not isinstance(self, AndPool)):
            raise ValueError(f"{type(self).__name__}: threshold {threshold!r} is not in 1..{b * b} (AndPool only)")
        out_shape = (H // b, W // b)
        super().__init__(in_shape=(H, W), block=b, packed=bool(packed), flat=bool(flat), threshold=k,
                         latch=bool(latch), name=name)
        self.out_shape = out_shape
        self.s_in = InPort(shape=((H * W + 7) // 8,) if packed else (H, W))
        self.s_out = OutPort(shape=(out_shape[0] * out_shape[1],) if flat else out_shape)


class AndPool(_BlockPool):
    """Block-wise AND (min-pool), or at least ``threshold`` of b*b, of a binary image; see the module docstring."""


class OrPool(_BlockPool):
    """Block-wise OR (max-pool) of a binary image; see the module docstring."""


class _AbstractPoolModel(_RecordingModel, PyLoihiProcessModel):
    s_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.uint8, precision=8)
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, bool, precision=1)
    _all = True

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._H, self._W = proc_params["in_shape"]
        self._b = proc_params["block"]
        self._packed = proc_params["packed"]
        self._flat = proc_params["flat"]
        self._k = proc_params["threshold"]
        self._latch = proc_params.get("latch", False)
        self._held = None

    def run_spk(self) -> None:
        if not self._latch:
            self._send("s_out", self._pool(self.s_in.recv()))
            return
        # latched: send the image pooled in the step before, then pool this step's (so the next
        # process gets its input at once instead of waiting for this step's pooling)
        if self._held is None:
            self._held = np.zeros(self.s_out.shape, dtype=bool)
        self._send("s_out", self._held)
        self._held = self._pool(self.s_in.recv())

    def _pool(self, x) -> np.ndarray:
        b = self._b
        if self._k < b * b:   # k-of-b*b: count each block's lit pixels
            img = (np.unpackbits(np.asarray(x, dtype=np.uint8), count=self._H * self._W) if self._packed
                   else (np.asarray(x).reshape(-1) != 0).view(np.uint8))
            out = count_blocks(img.reshape(self._H, self._W), b) >= self._k
            return out.reshape(-1) if self._flat else out
        if self._packed and self._W % 8 == 0:
            out = pool_packed(x, self._H, self._W, self._b, self._all)
            return out.reshape(-1) if self._flat else out
        if self._packed:
            img = np.unpackbits(np.asarray(x, dtype=np.uint8), count=self._H * self._W).reshape(self._H, self._W)
        else:
            img = (np.asarray(x).reshape(self._H, self._W) != 0).view(np.uint8)
        out = pool_rows_first(img, b, self._all)
        return out.reshape(-1) if self._flat else out


@implements(proc=AndPool, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt", "fixed_pt")
class PyAndPoolModel(_AbstractPoolModel):
    """AND pool, both tags (binary in, binary out: the same bits in float and fixed point)."""
    _all = True


@implements(proc=OrPool, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt", "fixed_pt")
class PyOrPoolModel(_AbstractPoolModel):
    """OR pool, both tags."""
    _all = False


# =============================================================================================
# Neurons
# =============================================================================================

class CondLIF(SelfRecording, AbstractProcess):
    """The paper's conductance-based LIF neuron (see the module docstring for the equations).

    Parameters are SI (seconds, volts); ``refractory_steps`` = round(t_ref / dt);
    ``reset_conductance``: g <- 0 at a spike and held at 0 while refractory (the model file's
    key). ``v``, ``g``, ``refrac`` give the initial state (defaults: V_rest, 0, 0)."""

    def __init__(self, *, shape: ty.Tuple[int, ...], dt: float, tau: float, tau_ge: float,
                 v_rest: float, v_exc: float, v_thresh: float, v_reset: float, refractory_steps: int,
                 reset_conductance: bool, v=None, g=None, refrac=None, start: int = 0,
                 name: ty.Optional[str] = None) -> None:
        super().__init__(shape=shape, dt=float(dt), tau=float(tau), tau_ge=float(tau_ge),
                         v_rest=float(v_rest), v_exc=float(v_exc), v_thresh=float(v_thresh),
                         v_reset=float(v_reset), refractory_steps=int(refractory_steps),
                         reset_conductance=bool(reset_conductance), start=int(start), name=name)
        self.a_in = InPort(shape=shape)
        self.s_out = OutPort(shape=shape)
        self.v_out = OutPort(shape=shape)
        self.g_out = OutPort(shape=shape)
        self.v = Var(shape=shape, init=np.full(shape, v_rest, dtype=float) if v is None else np.asarray(v, float))
        self.g = Var(shape=shape, init=np.zeros(shape) if g is None else np.asarray(g, float))
        self.refrac = Var(shape=shape, init=np.zeros(shape, dtype=int) if refrac is None
                          else np.asarray(refrac, int))


class DenseCondLIF(CondLIF):
    """``Dense`` and ``CondLIF`` in one process: the SNN's synapses and its neurons, as one Loihi
    core holds both (synaptic memory, dendritic sums and the neuron program).

    Input: the binary I10 image on ``s_in`` (``weights.shape[1]`` inputs); each step the neurons get
    the synaptic sum :math:`a[k] = W s[k-1]` of the *previous* step's input, exactly as Lava's
    ``Dense`` sends it (its ``a_buff``: the dendritic accumulation of step t-1, same float sum
    ``weights[:, s].sum(axis=1)``), then step as ``CondLIF``. So a network ``... -> Dense(W) ->
    CondLIF`` and ``... -> DenseCondLIF(W)`` give the same spikes step for step (tested); the fused
    one has one Lava process fewer, and each process costs Lava's per-step handshake
    (benchmarks/README.md). With ``delay=False`` the neurons get :math:`W s[k]` of this step's
    input instead, for an input that already arrives a step late (a latched ``AndPool``: the same
    timing end to end, tested). ``a_in`` is unused."""

    def __init__(self, *, weights: np.ndarray, delay: bool = True, **kwargs) -> None:
        w = np.asarray(weights, dtype=float)
        if w.ndim != 2:
            raise ValueError(f"DenseCondLIF weights must be 2-D (neurons, inputs), got shape {w.shape}")
        kwargs.setdefault("shape", (w.shape[0],))
        super().__init__(**kwargs)
        self.proc_params.overwrite("delay", bool(delay))
        self.s_in = InPort(shape=(w.shape[1],))
        self.weights = Var(shape=w.shape, init=w)
        self.a_buff = Var(shape=(w.shape[0],), init=np.zeros(w.shape[0]))


class _AbstractCondLIFModelFloat(_RecordingModel, PyLoihiProcessModel):
    """Forward-Euler conductance LIF in float64: :func:`neuromap.snn.model.neuron_step`."""

    a_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, bool, precision=1)
    v_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    g_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    v: np.ndarray = LavaPyType(np.ndarray, float)
    g: np.ndarray = LavaPyType(np.ndarray, float)
    refrac: np.ndarray = LavaPyType(np.ndarray, int)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        p = proc_params
        self._p = CondLIFParams(dt=p["dt"], tau=p["tau"], tau_ge=p["tau_ge"], v_rest=p["v_rest"], v_exc=p["v_exc"],
                                v_thresh=p["v_thresh"], v_reset=p["v_reset"], refractory_steps=p["refractory_steps"],
                                reset_conductance=p["reset_conductance"])
        self._start = p["start"]

    def _step(self, drive) -> None:
        if self.time_step <= self._start:
            self._send("s_out", np.zeros(self.s_out.shape, dtype=bool))
            self._send("v_out", self.v)
            self._send("g_out", self.g)
            return
        # the one definition of the step (neuromap.snn.model), on this model's own Vars
        v, g, refrac, spikes = neuron_step(self.v, self.g, self.refrac, drive, self._p)
        self.g[:] = g
        self.v[:] = v
        self.refrac[:] = refrac
        self._send("s_out", spikes)
        self._send("v_out", self.v)
        self._send("g_out", self.g)


@implements(proc=CondLIF, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PyCondLIFModelFloat(_AbstractCondLIFModelFloat):
    """``CondLIF``: the drive arrives on ``a_in`` (from ``Dense``)."""

    def run_spk(self) -> None:
        self._step(self.a_in.recv())


@implements(proc=DenseCondLIF, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PyDenseCondLIFModelFloat(_AbstractCondLIFModelFloat):
    """``DenseCondLIF``: Lava's ``PyDenseModelFloat.run_spk`` (send the buffered sum, then
    accumulate this step's input) followed by the neuron step on the sum it sent."""

    s_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, bool, precision=1)
    weights: np.ndarray = LavaPyType(np.ndarray, float)
    a_buff: np.ndarray = LavaPyType(np.ndarray, float)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._delay = proc_params.get("delay", True)

    def run_spk(self) -> None:
        if not self._delay:   # the input already arrives a step late (a latched AndPool)
            self._step(self.weights[:, self.s_in.recv().astype(bool)].sum(axis=1))
            return
        drive = self.a_buff.copy()
        self.a_buff[:] = self.weights[:, self.s_in.recv().astype(bool)].sum(axis=1)
        self._step(drive)


class RefractoryLIF(SelfRecording, LIF):
    """Lava's ``LIF`` (Loihi's CUBA neuron) plus Loihi's refractory delay.

    Extra parameters: ``refractory_period`` (steps v is held at 0 after a spike), ``refrac``
    (initial steps of refractoriness left), ``start`` (idle steps, see the module docstring),
    ``reset_current`` (u <- 0 at a spike and held at 0 while refractory; default off, Loihi's).
    All other parameters are those of :class:`lava.proc.lif.process.LIF`."""

    def __init__(self, *, shape: ty.Tuple[int, ...], refractory_period: int = 0, refrac=0,
                 start: int = 0, reset_current: bool = False, **kwargs) -> None:
        super().__init__(shape=shape, refractory_period=int(refractory_period), start=int(start),
                         reset_current=bool(reset_current), **kwargs)
        self.refrac = Var(shape=shape, init=np.broadcast_to(np.asarray(refrac, dtype=int), shape).copy())
        self.u_out = OutPort(shape=shape)
        self.v_out = OutPort(shape=shape)


class _RefractoryMixin(_RecordingModel):
    """The refractory step shared by the float and fixed models (Loihi semantics)."""

    def _init_refractory(self, proc_params):
        self._n_ref = int(proc_params["refractory_period"])
        self._start = int(proc_params["start"])
        self._reset_u = bool(proc_params["reset_current"])

    def run_spk(self) -> None:
        a_in = self.a_in.recv()
        if self.time_step <= self._start:
            self._send("s_out", np.zeros(self.s_out.shape, dtype=self._spike_dtype))
            self._send("u_out", self.u)
            self._send("v_out", self.v)
            return
        self._prepare()
        clamped = self.refrac > 0
        self.subthr_dynamics(activation_in=a_in)  # u and v integrate (Lava's own code)
        self.v[clamped] = 0
        self.refrac[clamped] -= 1
        spikes = self.spiking_activation() & ~clamped
        self.v[spikes] = 0
        self.refrac[spikes] = self._n_ref
        if self._reset_u:
            self.u[clamped | spikes] = 0
        self._send("s_out", spikes.astype(self._spike_dtype))
        self._send("u_out", self.u)
        self._send("v_out", self.v)


@implements(proc=RefractoryLIF, protocol=LoihiProtocol)
@requires(CPU)
@tag("bit_accurate_loihi", "fixed_pt")
class PyRefractoryLifModelFixed(_RefractoryMixin, AbstractPyLifModelFixed):
    """Lava's bit-accurate Loihi LIF with the refractory delay Lava leaves out.

    Built on Lava's ``AbstractPyLifModelFixed`` (its integer ``subthr_dynamics``) with the
    threshold scaling and spike test of Lava's ``PyLifModelBitAcc`` (Lava forbids subclassing a
    model that already implements a process, so those two methods are borrowed, not copied)."""

    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    vth: int = LavaPyType(int, np.int32, precision=17)
    refrac: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=6)
    u_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    v_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    _spike_dtype = np.int32
    scale_threshold = PyLifModelBitAcc.scale_threshold
    spiking_activation = PyLifModelBitAcc.spiking_activation

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self.effective_vth = 0
        self._init_refractory(proc_params)

    def _prepare(self):
        self.scale_bias()
        if not self.isthrscaled:
            self.scale_threshold()


@implements(proc=RefractoryLIF, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PyRefractoryLifModelFloat(_RefractoryMixin, AbstractPyLifModelFloat):
    """Lava's float LIF with the same refractory delay (isolates the CUBA approximation from the
    integer rounding of the fixed model)."""

    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    vth: float = LavaPyType(float, float)
    refrac: np.ndarray = LavaPyType(np.ndarray, int)
    u_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    v_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    _spike_dtype = float

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._init_refractory(proc_params)

    def _prepare(self):
        pass

    def spiking_activation(self):
        return self.v > self.vth


# =============================================================================================
# Learning
# =============================================================================================

class Alg1Dense(AbstractProcess):
    """Dense connection that learns with the paper's Algorithm 1 (see the module docstring).

    ``weights`` (n, N) float; ``omega, alpha, sigma, beta, w_min, w_max, dt`` as in the model;
    ``step0`` is the global training step of the first frame; ``lead`` is the number of Lava
    steps before the first frame reaches this process (0 when it comes straight from a source).
    ``dump_path``/``dump_at``: write the weights to that ``.npy`` file at that time step (Lava's
    ``weights.get()`` moves them one value per message). ``dump_every`` = T (> 0): also after each
    T frames (a training pass of a network that runs several), at time step ``lead + i*T``, to
    ``dump_path`` formatted with ``i - 1`` (e.g. ``"w-{}.npy"``), with the update count so far in
    ``"...-count.npy"`` beside it."""

    def __init__(self, *, weights: np.ndarray, omega: float, alpha: float, sigma: float, beta: float,
                 w_min: float, w_max: float, dt: float, step0: int = 0, lead: int = 0,
                 dump_path: ty.Optional[str] = None, dump_at: int = 0, dump_every: int = 0,
                 name: ty.Optional[str] = None) -> None:
        weights = np.asarray(weights, dtype=float)
        if weights.ndim != 2:
            raise ValueError("Alg1Dense: weights must be 2-D (n, N)")
        if dump_every and (dump_path is None or "{}" not in dump_path):
            raise ValueError("Alg1Dense: dump_every needs a dump_path with '{}' for the pass index")
        super().__init__(omega=float(omega), alpha=float(alpha), sigma=float(sigma), beta=float(beta),
                         w_min=float(w_min), w_max=float(w_max), dt=float(dt), step0=int(step0),
                         lead=int(lead), dump_path=dump_path, dump_at=int(dump_at),
                         dump_every=int(dump_every), name=name)
        n, N = weights.shape
        self.s_in = InPort(shape=(N,))
        self.label_in = InPort(shape=(1,))
        self.a_out = OutPort(shape=(n,))
        self.weights = Var(shape=(n, N), init=weights)
        self.a_buff = Var(shape=(n,), init=np.zeros(n))
        self.n_updates = Var(shape=(1,), init=0)


@implements(proc=Alg1Dense, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PyAlg1DenseModelFloat(PyLoihiProcessModel):
    """Algorithm 1 in float64: :func:`neuromap.snn.model.alg1_update` on this model's weights."""

    s_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, bool, precision=1)
    label_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=8)
    a_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, float)
    weights: np.ndarray = LavaPyType(np.ndarray, float)
    a_buff: np.ndarray = LavaPyType(np.ndarray, float)
    n_updates: np.ndarray = LavaPyType(np.ndarray, np.int64)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        p = proc_params
        self._p = Alg1Params(omega=p["omega"], alpha=p["alpha"], sigma=p["sigma"], beta=p["beta"],
                             w_min=p["w_min"], w_max=p["w_max"], dt=p["dt"])
        self._step0, self._lead = p["step0"], p["lead"]
        self._dump_path, self._dump_at = p["dump_path"], p["dump_at"]
        self._dump_every = p.get("dump_every", 0)

    def run_spk(self) -> None:
        self.a_out.send(self.a_buff)
        s = np.asarray(self.s_in.recv()).astype(bool)
        label = int(np.asarray(self.label_in.recv()).reshape(-1)[0])
        lit = np.flatnonzero(s)
        self.a_buff = self.weights[:, lit].sum(axis=1)
        k = self.time_step - 1 - self._lead
        if k >= 0 and lit.size and label > 0:
            alg1_update(self.weights, s, label, (self._step0 + k) * self._p.dt, self._p)
            self.n_updates[0] += 1
        if self._dump_every:
            i, r = divmod(self.time_step - self._lead, self._dump_every)
            if r == 0 and i > 0:
                path = self._dump_path.format(i - 1)
                np.save(path, self.weights)
                np.save(path[:-4] + "-count.npy" if path.endswith(".npy") else path + "-count",
                        np.asarray(self.n_updates))
        elif self._dump_path is not None and self.time_step == self._dump_at:
            np.save(self._dump_path, self.weights)


class LabelLIF(SelfRecording, LearningLIF):
    """Lava's ``LearningLIF`` with a refractory delay and the leg label as third factor.

    Extra parameters: ``refractory_period``, ``refrac``, ``start``, ``reset_current`` (as ``RefractoryLIF``);
    ``alpha``, ``beta``, ``dt``, ``step0``, ``y2_scale``, ``y3_scale`` (the third factor, see the
    module docstring);
    ``label_lead`` (Lava steps before the first label arrives, 0 when straight from the source)."""

    def __init__(self, *, shape: ty.Tuple[int, ...], refractory_period: int = 0, refrac=0, start: int = 0,
                 reset_current: bool = False,
                 alpha: float = 0.0, beta: float = 0.0, dt: float = 1.0, step0: int = 0,
                 y2_scale: int = 127, y3_scale: int = 127, label_lead: int = 0, **kwargs) -> None:
        for nm, val in (("y2_scale", y2_scale), ("y3_scale", y3_scale)):
            if not 0 <= int(val) <= 127:
                raise ValueError(f"LabelLIF: {nm} must be a 7-bit trace value (0..127), got {val}")
        super().__init__(shape=shape, refractory_period=int(refractory_period), start=int(start),
                         reset_current=bool(reset_current), alpha=float(alpha), beta=float(beta), dt=float(dt), step0=int(step0),
                         y2_scale=int(y2_scale), y3_scale=int(y3_scale), label_lead=int(label_lead), **kwargs)
        self.refrac = Var(shape=shape, init=np.broadcast_to(np.asarray(refrac, dtype=int), shape).copy())
        self.u_out = OutPort(shape=shape)
        self.v_out = OutPort(shape=shape)


@implements(proc=LabelLIF, protocol=LoihiProtocol)
@requires(CPU)
@tag("bit_accurate_loihi", "fixed_pt")
class PyLabelLifModelFixed(_RecordingModel, LearningNeuronModelFixed, AbstractPyLifModelFixed):
    """Bit-accurate Loihi LIF (Lava's integer dynamics) + refractory delay + label third factor."""

    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    vth: int = LavaPyType(int, np.int32, precision=17)
    refrac: np.ndarray = LavaPyType(np.ndarray, np.int32, precision=6)
    u_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    v_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    scale_threshold = PyLifModelBitAcc.scale_threshold
    spiking_activation = PyLifModelBitAcc.spiking_activation

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self.effective_vth = 0
        p = proc_params
        self._n_ref = int(p["refractory_period"])
        self._start = int(p["start"])
        self._reset_u = bool(p["reset_current"])
        self._alpha, self._beta, self._dt = p["alpha"], p["beta"], p["dt"]
        self._step0, self._lead = p["step0"], p["label_lead"]
        self._y2s, self._y3s = p["y2_scale"], p["y3_scale"]
        self._n = int(np.prod(p["shape"]))

    def run_spk(self) -> None:
        a_in = self.a_in.recv()
        label = int(np.asarray(self.a_third_factor_in.recv()).reshape(-1)[0])
        bap = np.zeros(self._n, dtype=bool)
        y2 = np.zeros(self._n, dtype=np.int32)
        y3 = np.zeros(self._n, dtype=np.int32)
        k = self.time_step - 1 - self._lead
        if k >= 0 and 0 < label <= self._n:
            t = (self._step0 + k) * self._dt
            bap[label - 1] = True
            y2[label - 1] = int(round(self._y2s * np.exp(-self._alpha * t)))
            y3[label - 1] = int(round(self._y3s * np.exp(-self._beta * t)))
        if self.time_step <= self._start:
            spikes = np.zeros(self._n, dtype=bool)
        else:
            self.scale_bias()
            if not self.isthrscaled:
                self.scale_threshold()
            clamped = self.refrac > 0
            self.subthr_dynamics(activation_in=a_in)
            self.v[clamped] = 0
            self.refrac[clamped] -= 1
            spikes = self.spiking_activation() & ~clamped
            self.v[spikes] = 0
            self.refrac[spikes] = self._n_ref
            if self._reset_u:
                self.u[clamped | spikes] = 0
        self.y2 = y2
        self.y3 = y3
        self._send("s_out", spikes.astype(np.int32))
        self._send("s_out_bap", bap)
        self._send("s_out_y1", np.zeros(self._n, dtype=np.int32))
        self._send("s_out_y2", y2)
        self._send("s_out_y3", y3)
        self._send("u_out", self.u)
        self._send("v_out", self.v)


# ---------------------------------------------------------------------------------------------
# Lava's fixed-point LearningDense model without its N x N temporary



@implements(proc=LearningDense, protocol=LoihiProtocol)
@requires(CPU)
@tag("bit_approximate_loihi", "fixed_pt")
class PyLearningDenseModelBitApproxFast(LearningConnectionModelBitApproximate, AbstractPyDenseModelBitAcc):
    """Lava's ``PyLearningDenseModelBitApproximate``, same arithmetic and random streams.

    Lava evaluates the pre-synaptic traces at the pre-synaptic spike times as
    ``x_traces_history[tx, i].diagonal()``, which builds an N x N temporary (3600 x 3600 int64,
    ~100 MB, twice per step); this model gathers the same N values directly. Select it with
    ``Loihi2SimCfg(..., exception_proc_model_map={LearningDense: PyLearningDenseModelBitApproxFast})``.
    With ``LearningDense(..., dump_path=..., dump_at=...)`` it also writes the weights to that
    ``.npy`` file after the learning phase of that time step.
    """

    run_spk = PyLearningDenseModelBitApproximate.run_spk

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self.num_weight_bits: int = self.proc_params.get("num_weight_bits", 8)
        self._dump_path = self.proc_params.get("dump_path")
        self._dump_at = self.proc_params.get("dump_at", 0)

    def run_lrn(self) -> None:
        super().run_lrn()
        if self._dump_path is not None and self.time_step == self._dump_at:
            np.save(self._dump_path, self.weights)

    def _extract_applier_evaluated_traces(self, x_traces_history, y_traces_history):
        idx = np.arange(self.tx.shape[0])
        return {
            "x1_x0": x_traces_history[self.tx, 0, idx][np.newaxis, :],
            "x2_x0": x_traces_history[self.tx, 1, idx][np.newaxis, :],
            "y1_x0": y_traces_history[self.tx, 0].T,
            "y2_x0": y_traces_history[self.tx, 1].T,
            "y3_x0": y_traces_history[self.tx, 2].T,
            "x1_y0": x_traces_history[self.ty, 0],
            "x2_y0": x_traces_history[self.ty, 1],
            "y1_y0": y_traces_history[self.ty, 0].diagonal()[:, np.newaxis],
            "y2_y0": y_traces_history[self.ty, 1].diagonal()[:, np.newaxis],
            "y3_y0": y_traces_history[self.ty, 2].diagonal()[:, np.newaxis],
            "x1_u": x_traces_history[-1, 0][np.newaxis, :],
            "x2_u": x_traces_history[-1, 1][np.newaxis, :],
            "y1_u": y_traces_history[-1, 0][:, np.newaxis],
            "y2_u": y_traces_history[-1, 1][:, np.newaxis],
            "y3_u": y_traces_history[-1, 2][:, np.newaxis],
        }


# =============================================================================================
# The conductance neuron in fixed point (Loihi 2 programmable neuron)
# =============================================================================================

class CondLIFInt(SelfRecording, AbstractProcess):
    """The paper's conductance LIF in integers, as a Loihi 2 programmable neuron would run it:
    integer g and g * (E_x - x), 24-bit state (:mod:`neuromap.loihi.cond_fixed`).

    ``params``: :meth:`neuromap.loihi.cond_fixed.CondFixedParams.to_dict`; ``g``, ``x``, ``refrac``:
    the initial integer state (default 0); ``start``: idle steps (see the module docstring).
    Inputs ``a_in`` and ``a_lo_in``: the integer synaptic sums of the high and the low 8-bit synapses
    of each 16-bit weight (two Lava ``Dense``, fixed point); the drive is ``(a_in << 8) + a_lo_in``.
    Outputs ``s_out`` and the traces ``x_out``, ``g_out``."""

    def __init__(self, *, shape: ty.Tuple[int, ...], params: dict, g=0, x=0, refrac=0, start: int = 0,
                 name: ty.Optional[str] = None) -> None:
        super().__init__(shape=shape, params=dict(params), start=int(start), name=name)
        self.a_in = InPort(shape=shape)
        self.a_lo_in = InPort(shape=shape)
        self.s_out = OutPort(shape=shape)
        self.x_out = OutPort(shape=shape)
        self.g_out = OutPort(shape=shape)
        self.g = Var(shape=shape, init=np.broadcast_to(np.asarray(g, np.int64), shape).copy())
        self.x = Var(shape=shape, init=np.broadcast_to(np.asarray(x, np.int64), shape).copy())
        self.refrac = Var(shape=shape, init=np.broadcast_to(np.asarray(refrac, np.int64), shape).copy())


@implements(proc=CondLIFInt, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PyCondLIFIntModelFixed(_RecordingModel, PyLoihiProcessModel):
    """Integer conductance LIF: :func:`neuromap.loihi.cond_fixed.cond_step` on this model's Vars."""

    a_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    a_lo_in: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    s_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=1)
    x_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    g_out: PyOutPort = LavaPyType(PyOutPort.VEC_DENSE, np.int32, precision=24)
    g: np.ndarray = LavaPyType(np.ndarray, np.int64, precision=24)
    x: np.ndarray = LavaPyType(np.ndarray, np.int64, precision=24)
    refrac: np.ndarray = LavaPyType(np.ndarray, np.int64, precision=8)

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._p = CondFixedParams(**proc_params["params"])
        self._start = proc_params["start"]

    def run_spk(self) -> None:
        a = (np.asarray(self.a_in.recv()).astype(np.int64) << 8) + np.asarray(self.a_lo_in.recv()).astype(np.int64)
        if self.time_step <= self._start:
            self._send("s_out", np.zeros(self.s_out.shape, dtype=np.int32))
        else:
            g, x, r, spikes = cond_step(np.asarray(self.g, np.int64), np.asarray(self.x, np.int64),
                                        np.asarray(self.refrac, np.int64), a, self._p)
            self.g[:] = g
            self.x[:] = x
            self.refrac[:] = r
            self._send("s_out", spikes.astype(np.int32))
        self._send("x_out", self.x)
        self._send("g_out", self.g)


# =============================================================================================
# One recorder process for four ports (kept for the benchmark's ablation; the networks record
# in the processes themselves, SelfRecording)
# =============================================================================================

class TraceSink(AbstractProcess):
    """Record four ports every step, each into its own ``.npy`` file (``np.memmap``): row
    ``time_step - 1`` of ``shapes[i]`` into ``paths[i]`` as ``dtypes[i]``.

    One process instead of four ``SpikeSink`` s: each Lava process costs a per-step handshake
    with the runtime, and the four sinks of a pipeline run were measured to cost as much as the
    rest of the network (``benchmarks/test_bench_lava_floor.py``). Ports ``a0`` .. ``a3`` must all
    be connected."""

    N_PORTS = 4

    def __init__(self, *, shapes, buffer: int, paths, dtypes, name: ty.Optional[str] = None) -> None:
        shapes = [tuple(int(x) for x in s) for s in shapes]
        if not len(shapes) == len(paths) == len(dtypes) == self.N_PORTS:
            raise ValueError(f"TraceSink records exactly {self.N_PORTS} ports")
        super().__init__(shapes=shapes, buffer=int(buffer), paths=[str(p) for p in paths],
                         dtypes=[str(d) for d in dtypes], name=name)
        self.a0 = InPort(shape=shapes[0])
        self.a1 = InPort(shape=shapes[1])
        self.a2 = InPort(shape=shapes[2])
        self.a3 = InPort(shape=shapes[3])


class _AbstractTraceSinkModel(PyLoihiProcessModel):
    a0 = a1 = a2 = a3 = None

    def __init__(self, proc_params):
        super().__init__(proc_params)
        self._n = proc_params["buffer"]
        self._mm = [np.lib.format.open_memmap(p, mode="w+", dtype=np.dtype(d), shape=(self._n,) + tuple(s))
                    for p, d, s in zip(proc_params["paths"], proc_params["dtypes"], proc_params["shapes"])]

    def run_spk(self) -> None:
        k = self.time_step - 1
        for port, mm in zip((self.a0, self.a1, self.a2, self.a3), self._mm):
            x = np.asarray(port.recv())
            if k < self._n:
                mm[k] = stored(x, mm.dtype)
        if k == self._n - 1:
            for mm in self._mm:
                mm.flush()


@implements(proc=TraceSink, protocol=LoihiProtocol)
@requires(CPU)
@tag("floating_pt")
class PyTraceSinkModelFloat(_AbstractTraceSinkModel):
    a0: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    a1: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    a2: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)
    a3: PyInPort = LavaPyType(PyInPort.VEC_DENSE, float)


@implements(proc=TraceSink, protocol=LoihiProtocol)
@requires(CPU)
@tag("fixed_pt")
class PyTraceSinkModelFixed(_AbstractTraceSinkModel):
    a0: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    a1: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    a2: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
    a3: PyInPort = LavaPyType(PyInPort.VEC_DENSE, np.int32, precision=24)
