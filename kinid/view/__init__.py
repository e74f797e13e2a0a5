"""Seeing a run: its 3D scene, ``report.html`` and the live viewer of ``kinid view``.

:mod:`kinid.view.scene` turns a run into plain data, :mod:`kinid.view.visuals` reads what the
model's file draws, :mod:`kinid.view.page` makes one self-contained HTML page of it (the viewer
in ``static/viewer.js`` is kinid's own small WebGL renderer: no library, nothing fetched),
:mod:`kinid.view.report` writes ``report.html`` and :mod:`kinid.view.server` serves the page on
localhost.
"""
