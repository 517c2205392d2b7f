"""The depth-camera tracker, one module per stage.

* :mod:`~catchsim_server.tracker.config`: the scene's ``camera:`` section (pydantic);
* :mod:`~catchsim_server.tracker.camera`: pinhole geometry, projection and deprojection;
* :mod:`~catchsim_server.tracker.render`: TinyRenderer frames, detection, occlusion (PyBullet);
* :mod:`~catchsim_server.tracker.noise`: the noise models (AWGN at an SNR, depth-dependent);
* :mod:`~catchsim_server.tracker.ideal`: kinematic tracks of a throw without a world, for
  datasets and the fast studies;
* :mod:`~catchsim_server.tracker.pipeline`: :class:`Tracker`, the per-frame pipeline the
  service steps (render -> detect -> deproject -> corrupt -> delay).

This ``__init__`` imports nothing, so ``config``, ``camera``, ``noise`` and ``ideal`` load
without PyBullet (the client uses them).
"""
