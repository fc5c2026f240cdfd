"""Annotate and review keypoints on scans in the browser (`python -m semkp.annotate`).

A local web app over a folder in the original layout (ROOT/clouds/*.ply,
ROOT/annotations/*.csv): a list of the scans with their state and, with a model, their
lowest keypoint confidence and, with a shape model, their keypoints' plausibility (the shape decoder's energy)
(a review queue, least sure or least plausible first); the open scan named in the URL
(#scan=NAME); a WebGL view of the cloud (three.js, vendored under static/vendor/three)
coloured by camera, height or predicted heat; keypoints placed by clicking the cloud,
moved by dragging, undo/redo, the model's keypoints as a first draft; saves written
atomically, with edits made elsewhere detected. User guide: docs/annotate.md.

    folder.py       the scan folder: list, clouds, annotations, saves (no HTTP)
    predictions.py  first drafts: a checkpoint (or the bundled model) or predict's files
    jobs.py         background preprocessing of saved scans
    server.py       HTTP routes over folder.py (standard library http.server)
    app.py          the command: config -> folder -> server
    static/         the page: index.html, *.js, style.css, vendor/three
"""
