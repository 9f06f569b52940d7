"""Jobs: the engine's work run away from the event loop, on an executor.

The :class:`~service.jobs.executor.Executor` protocol and its errors, the local process
pool and the Dask executor that implement it, the worker tasks (pure functions on plain
data), the job runner that queues, retries and records segmentation jobs, their progress,
their result documents and signed callbacks, and the seeding of the default libraries.
Nothing here imports the HTTP layer.
"""
