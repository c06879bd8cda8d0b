import subprocess
import sys

import pytest

# Page faults of tensors allocated, written and freed in turn, before and after keep_freed_memory, in a
# fresh process (glibc's settings are per process and cannot be reset). 40 MiB is above glibc's
# largest default threshold, so by default every allocation is mapped anew and faulted in page by page.
FAULTS = """
import resource, torch
from dpi.entry import keep_freed_memory

def faults():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        torch.empty(10 << 20).fill_(1.0)
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

faults()
default = faults()
applied = keep_freed_memory()
faults()
# the steady state: a round soon after the call may still fault one or two tensors in, as the heap grows
print(applied, default, min(faults() for _ in range(4)))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_memory_is_reused_without_page_faults():
    out = subprocess.run([sys.executable, "-c", FAULTS], capture_output=True, text=True, check=True).stdout
    applied, default, kept = out.split()
    if applied != "True":
        pytest.skip("not glibc")
    assert int(default) > 10 * 10_000  # ten 40 MiB tensors of 4 KiB pages, each page faulted in
    assert int(kept) < int(default) / 50
