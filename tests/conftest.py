"""What every test of the suite starts from."""

import signal


def pytest_configure(config):
    # A shell starts a background job with SIGINT ignored; its children inherit that, and Python
    # then leaves it ignored. The tests that press Ctrl-C on a child (`previs run`, `previs view`,
    # a long `World.step`) need it as in a terminal, however the suite was started.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
