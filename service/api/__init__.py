"""The HTTP layer: the FastAPI app, its routes, and the server side of an upload.

:func:`service.api.app.create_app` builds the app and its lifespan (store, executor,
progress, job runner); ``routes/`` holds one router per resource, ``static/`` the page's
files. The API reads uploads through :mod:`service.ingest`, keeps them in
:mod:`service.store` and runs the engine as jobs of :mod:`service.jobs`.
"""
