import sys

from bench.runtime import deferred_mf4, stop_signal

stop_signal.install()  # before the heavy imports: an early SIGINT/SIGTERM is a graceful stop
deferred_mf4.install()  # python-can without asammdf's import until a .mf4 is opened

from controller.node import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
