"""Preloaded into every worker process of the local Dask cluster (:class:`.runner.Cluster`): the worker
ignores SIGINT. Ctrl-C at a terminal goes to the whole process group; the client alone acts on it (it
cancels the run and shuts the cluster down), and workers that reacted too would only print tracebacks of
the tasks they were running."""

import signal
import threading

if threading.current_thread() is threading.main_thread():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
