"""Exhaustive census of 1-3 bit errors on E2E-protected command frames (docs/can.md, E2E).

Counts, over every pattern of 1, 2 and 3 flipped bits in three sample ThrusterCommand frames,
how many the profile 2 CRC alone misses and how many the full receiver check (CRC + counter)
accepts. Run: .venv/bin/python -m scripts.e2e_bitflip_census  (about 30 s).
"""

from __future__ import annotations

import itertools

from drivers.can_dbc import load_database
from drivers.e2e import E2EChecker, E2EResult
from drivers.thruster_can import encode_command


def main() -> None:
    db = load_database()
    msg = db.message("ThrusterCommand")
    patterns = crc_missed = accepted = 0
    for counter in (0, 7, 15):
        prev = encode_command(db, (counter - 1) % 16, 0.0, 0.0, 0.0, 0.0, True)
        good = encode_command(db, counter, 100.0 * counter, -50.0, 0.1, -0.2, True)
        base = int.from_bytes(good, "little")
        for k in (1, 2, 3):
            for bits in itertools.combinations(range(64), k):
                v = base
                for b in bits:
                    v ^= 1 << b
                data = v.to_bytes(8, "little")
                patterns += 1
                checker = E2EChecker(msg)
                checker.check(prev)  # reference: the frame before
                result = checker.check(data)
                crc_missed += result is not E2EResult.CRC and result is not \
                    E2EResult.WRONG_LENGTH
                accepted += result.accepted
    print(f"patterns {patterns}, missed by the CRC alone {crc_missed}, "
          f"accepted by the full check {accepted}")


if __name__ == "__main__":
    main()
