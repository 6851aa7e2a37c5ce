"""Lava ``Process`` classes and their ``ProcessModel`` s, and nothing else.

Lava's compiler imports every ``.py`` file in the folder of a Process class while it looks for
ProcessModels (docs/design.md sec. 4), so this folder holds one module, :mod:`.procs`:

- ``FrameSource`` / ``PackedFrameSource`` (stream frames and leg labels into a network, one frame
  per step, packed bits for large frames), ``BitUnpack``, ``SpikeSink`` (streams any port to an
  ``.npy`` file) and ``SelfRecording`` (neuromap's processes write their own out-ports to ``.npy``
  files: no sink process, no per-step handshake for recording);
- ``AndPool`` / ``OrPool`` as logic;
- ``CondLIF`` (the paper's conductance neuron, ``floating_pt``), ``DenseCondLIF`` (Dense and CondLIF in one
  process, for runs without learning) and ``RefractoryLIF`` (Loihi's
  integer CUBA LIF with a refractory delay, ``fixed_pt``; also a float model);
- ``Alg1Dense`` (Algorithm 1 as a plastic dense connection, float), ``LabelLIF`` (a learning
  neuron whose third factor is the leg label) and ``PyLearningDenseModelBitApproxFast`` (Lava's
  fixed-point ``LearningDense`` model without its N x N temporary).

Build networks with :mod:`neuromap.snn.lava_float` / :mod:`neuromap.snn.lava_fixed`, run
them through :mod:`neuromap.lava_net.runner`.
"""
