import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Physics tests run single-threaded (deterministic, and fastest for these batch sizes)."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
