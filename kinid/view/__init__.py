"""Seeing a run: its 3D scene, ``report.html`` and the live viewer of ``kinid view``.

:mod:`kinid.view.scene` turns a run into plain data, :mod:`kinid.view.visuals` reads what the
model's file draws (a URDF or xacro here, an MJCF through MuJoCo in
:mod:`kinid.view.mjcf_visuals`), :mod:`kinid.view.estimate` predicts for a model and a recording
without a run, :mod:`kinid.view.page` makes one self-contained HTML page of it (the viewer
in ``static/viewer.js`` is kinid's own small WebGL renderer: no library, nothing fetched),
:mod:`kinid.view.report` writes ``report.html`` and :mod:`kinid.view.server` serves the page on
localhost.
"""
