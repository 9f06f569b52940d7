"""Test hook: a recording that kills the worker running it, every time.

Only on ``PYTHONPATH`` in the tests that want it (``tests/service/test_attempts.py``),
never in an installed service: Python imports ``sitecustomize`` at start-up, so the
server and every worker it spawns load this. When ``DMPSEG_TEST_POISON_SHA256`` is set,
``service.jobs.tasks.segment_recording`` is wrapped: given the recording whose SHA-256
it names, the worker appends its pid to ``DMPSEG_TEST_POISON_LOG`` and dies with
``os._exit`` (as an out-of-memory kill or a segfault would end it); with
``DMPSEG_TEST_POISON_KILLS_SERVER`` it SIGKILLs its parent, the server, first.
"""

import os

if os.environ.get("DMPSEG_TEST_POISON_SHA256"):
    import functools
    import hashlib
    import signal

    from service.jobs import tasks

    _original = tasks.segment_recording

    @functools.wraps(_original)
    def _segment_recording(data, *args, **kwargs):
        if hashlib.sha256(data).hexdigest() == os.environ["DMPSEG_TEST_POISON_SHA256"]:
            log = os.environ.get("DMPSEG_TEST_POISON_LOG")
            if log:
                with open(log, "a") as stream:
                    stream.write(f"{os.getpid()}\n")
            if os.environ.get("DMPSEG_TEST_POISON_KILLS_SERVER"):
                os.kill(os.getppid(), signal.SIGKILL)
            os._exit(70)
        return _original(data, *args, **kwargs)

    tasks.segment_recording = _segment_recording
