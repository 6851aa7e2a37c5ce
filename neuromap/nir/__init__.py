"""NIR (the Neuromorphic Intermediate Representation, package ``nir`` 1.0) in and out of neuromap.

:mod:`neuromap.nir.export` writes a trained model directory as a NIR graph;
:mod:`neuromap.nir.import_` turns a NIR graph of supported nodes into a
:class:`neuromap.snn.graph.Network` and a model directory; :mod:`neuromap.nir.model` reads such a
directory back. The conventions NIR leaves open, and neuromap's choices, are in ``docs/nir.md``.
"""


def require_nir():
    """The ``nir`` package, or a one-line UserError saying how to install it."""
    try:
        import nir
    except ModuleNotFoundError:
        from neuromap.errors import UserError

        raise UserError("NIR export and import need the package 'nir' (pip install 'nir>=1.0.8,<1.1')") from None
    return nir
