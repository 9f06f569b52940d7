"""The client side: a separate program that talks to a dmpseg server over HTTP only.

:class:`Client` (the Python client), ``dmpseg upload`` (:mod:`service.client.folder_upload`
and its state file) and :mod:`service.client.local_server`, which starts ``dmpseg serve``
as a subprocess for tests and benchmarks. It imports no server layer.
"""

from service.client.api_client import ApiError, Client

__all__ = ["ApiError", "Client"]
