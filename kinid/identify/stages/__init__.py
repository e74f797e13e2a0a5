"""The stages of an identification run, one module each (see :mod:`kinid.identify.run`).

:mod:`~kinid.identify.stages.base` holds the :class:`~kinid.identify.stages.base.Stage` protocol
and what several stages share; ``prepare``, ``initial_guess``, ``autoencoder``, ``refine``,
``explore``, ``gauge`` and ``report`` are the default pipeline's stages.
"""
