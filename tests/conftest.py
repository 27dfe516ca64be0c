import torch

torch.set_num_threads(1)


def pytest_addoption(parser):
    """`--visa-address`: run tests/hardware against the instrument at this VISA resource string."""
    parser.addoption(
        "--visa-address",
        action="append",
        default=[],
        metavar="NAME=ADDRESS",
        help="a real instrument for tests/hardware, e.g. --visa-address source=TCPIP::192.168.1.21::5025::SOCKET "
        "(or just the address of the source); tests/hardware is skipped without it",
    )
