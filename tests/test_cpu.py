"""CPU features: flags read from /proc/cpuinfo text, and the bf16-or-fp32 choice they drive."""

from __future__ import annotations

from pathlib import Path

from adqn.cpu import CpuInfo, auto_precision, native_bf16, parse_cpuinfo, read_cpu_info

# Abridged /proc/cpuinfo entries of the two kinds of machine this project trains on.
XEON_AMX = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz
flags\t\t: fpu sse sse2 avx avx2 fma avx512f avx512bw avx512_bf16 avx512_fp16 amx_bf16 amx_tile amx_int8
"""
EPYC_AVX2 = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC
flags\t\t: fpu sse sse2 avx avx2 fma f16c bmi2 sha_ni vaes
"""
ARM64 = """processor\t: 0
BogoMIPS\t: 50.00
Features\t: fp asimd evtstrm aes pmull sha1 sha2 crc32 bf16
"""


def test_an_amx_xeon_computes_bf16_natively() -> None:
    cpu = parse_cpuinfo(XEON_AMX + "\n" + XEON_AMX.replace("processor\t: 0", "processor\t: 1"))
    assert cpu.model == "Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz"
    assert {"amx_bf16", "avx512_bf16", "avx2"} <= cpu.flags
    choice = auto_precision(cpu)
    assert choice.precision == "bf16"
    assert "amx_bf16/avx512_bf16" in choice.reason


def test_an_avx2_epyc_stays_in_fp32() -> None:
    cpu = parse_cpuinfo(EPYC_AVX2)
    assert cpu.model == "AMD EPYC" and "avx2" in cpu.flags
    choice = auto_precision(cpu)
    assert choice.precision == "fp32"
    assert choice.reason.startswith("AMD EPYC: no amx_bf16/avx512_bf16")


def test_only_amx_or_avx512_bf16_count_as_native() -> None:
    assert native_bf16({"amx_bf16"}) and native_bf16({"avx512_bf16"})
    # AVX-512 without its BF16 extension, AMX without its bf16 unit, and Arm's bf16 do not qualify.
    assert not native_bf16({"avx512f", "avx512bw", "amx_tile", "amx_int8", "avx2"})
    assert not native_bf16(parse_cpuinfo(ARM64).flags)
    assert not native_bf16(set())


def test_a_machine_without_cpuinfo_falls_back_to_fp32(tmp_path: Path) -> None:
    cpu = read_cpu_info(tmp_path / "no-such-file")
    assert cpu.flags == frozenset() and cpu.model
    assert auto_precision(cpu).precision == "fp32"
    (tmp_path / "cpuinfo").write_text("garbage without colons\n\n")
    assert read_cpu_info(tmp_path / "cpuinfo").flags == frozenset()


def test_this_machine_is_read() -> None:
    cpu = read_cpu_info()
    assert isinstance(cpu, CpuInfo) and cpu.model
    assert auto_precision(cpu).precision == ("bf16" if native_bf16(cpu.flags) else "fp32")
