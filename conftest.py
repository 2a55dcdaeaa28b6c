"""pytest settings for the whole checkout: notebooks/ and solutions/ are collected from here too.

nbval starts one kernel per notebook. Two kernels started at the same instant (``make notebooks``
runs two at once) can race for the same ZeroMQ ports, and the loser exits before it answers, which
failed a CI run ("Kernel died before replying to kernel_info"; the same notebook passed alone). A
kernel that dies before answering is started again, up to three times in all; a kernel that starts
and then fails a cell is not retried.
"""

import logging

import pytest

_ATTEMPTS = 3


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config):
    try:
        from nbval import kernel
    except ImportError:  # nbval not installed: nothing to patch
        return
    start = kernel.start_new_kernel
    if getattr(start, "retries_a_dead_kernel", False):
        return

    def start_new_kernel(*args, **kwargs):
        for attempt in range(1, _ATTEMPTS + 1):
            try:
                return start(*args, **kwargs)
            except RuntimeError as error:
                if "died" not in str(error) or attempt == _ATTEMPTS:
                    raise
                logging.getLogger("nbval").warning("kernel died at start; starting it again")

    start_new_kernel.retries_a_dead_kernel = True
    kernel.start_new_kernel = start_new_kernel
