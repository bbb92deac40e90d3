"""mastsway.tuner: tune a mast by eye in the browser, then let the fit finish the job
(``mastsway tune``; thesis section 7.1, steps 1-3 made interactive).

* :mod:`.session` -- the shared state: a calibrated fit set-up, the recording,
  simulate / sensitivity / save / refine;
* :mod:`.refine_job` -- "fit from here" in a background thread, live progress, cancel;
* :mod:`.app` -- the Starlette application (page + JSON API);
* :mod:`.server` -- uvicorn on a local socket;
* ``static/`` -- the page: plain HTML, CSS and JavaScript, plots drawn on <canvas>
  (no CDN, works offline).
"""
