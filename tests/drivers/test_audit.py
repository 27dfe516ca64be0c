import pytest

from drivers.audit import AuditLog
from drivers.errors import DriverError


def test_commands_are_appended_one_line_each_with_a_timestamp(tmp_path):
    path = tmp_path / "run" / "audit.log"
    log = AuditLog(path)
    log.record("src", ":SOUR1:VOLT 0.01")
    log.close()
    AuditLog(path).record("dmm", "READ?")
    lines = path.read_text().splitlines()
    assert [line.split("\t")[1:] for line in lines] == [["src", ":SOUR1:VOLT 0.01"], ["dmm", "READ?"]]


def test_a_link_at_the_audit_log_is_refused_and_its_target_untouched(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    (tmp_path / "audit.log").symlink_to(target)
    with pytest.raises(DriverError, match="symbolic link"):
        AuditLog(tmp_path / "audit.log")
    assert target.read_text() == "keep me\n"
