"""A driver of an amplifier switched in decades of gain, registered only by the tests that ask for it.

It is what a second amplifier driver declares to plug in: its config, its fields and their checks, its
link settings, how it is set on a link and what the run records of it, and nothing in drivers/station.py
or drivers/factory.py. It listens on a serial link at 115200 baud, 8N1: `GAIN <decade>` sets a gain of
10^decade V/A (3 to 11), `MODE LN` or `MODE HS` its low-noise or high-speed mode.
"""

from dataclasses import dataclass

from drivers.registry import AmplifierDriver, ConfigField

DECADES = range(3, 12)
LINK = dict(baudrate=115200, bytesize=8, parity="N", stopbits=1, termination="\n")


def whole_decade(value):
    """A decade as the station file gives it (a number) -> the decade, if the amplifier has it."""
    if value != int(value) or int(value) not in DECADES:
        raise ValueError(f"{value:g} is not a decade of gain the amplifier has ({DECADES[0]} to {DECADES[-1]})")
    return int(value)


@dataclass(frozen=True)
class DecadeConfig:
    port: str
    decade: int
    low_noise: bool = True

    @property
    def gain_volts_per_amp(self):
        return 10.0 ** self.decade


@dataclass(frozen=True)
class DecadeSetting:
    decade: int
    mode: str
    commands: tuple

    @property
    def gain_volts_per_amp(self):
        return 10.0 ** self.decade

    def describe(self):
        return f"decade amplifier at 1e{self.decade} V/A ({self.mode})"


def open_decade(link, config, pause):
    mode = "LN" if config.low_noise else "HS"
    commands = (f"GAIN {config.decade}", f"MODE {mode}")
    for i, command in enumerate(commands):
        if i:
            pause(0.05)
        link.write(command)
    return DecadeSetting(config.decade, mode, commands)


DRIVER = AmplifierDriver(
    "decade_amplifier", DecadeConfig,
    fields={"port": ConfigField(str), "decade": ConfigField(float, normalise=whole_decade),
            "low_noise": ConfigField(bool, required=False, default=True)},
    link=LINK, open=open_decade,
    record=lambda setting: {"decade": setting.decade, "mode": setting.mode, "commands": list(setting.commands)},
    fixed_gain_refusal="a decade amplifier's gain is its decade",
)

AMPLIFIER = {"driver": "decade_amplifier", "port": "/dev/ttyUSB1", "decade": 8, "low_noise": False}
"""The `current_readout.amplifier` section of a station whose amplifier it is."""
