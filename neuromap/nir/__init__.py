"""NIR (the Neuromorphic Intermediate Representation, package ``nir`` 1.0) in and out of neuromap.

:mod:`neuromap.nir.export` writes a trained model directory as a NIR graph;
:mod:`neuromap.nir.import_` turns a NIR graph of supported nodes into a
:class:`neuromap.snn.graph.Network` and a model directory; :mod:`neuromap.nir.model` reads such a
directory back. The conventions NIR leaves open, and neuromap's choices, are in ``docs/nir.md``.
"""
