"""SSP files: written valid against fmpy's schema, read back (archive and folder), the same
as fmpy's reader, and loaded and run by libcosim (equal to this master's Jacobi mode)."""

from __future__ import annotations

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from bench.master_cases import run_libcosim
from cosim.engine.master import Master
from cosim.engine.ssp import Connection, System, read_system, validate_ssd_bytes, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def small(fmus):
    return System(
        name="small",
        components={"Src": fmus["Ramp"], "A": fmus["Feedthrough"], "D": fmus["CDahlquist"]},
        connections=[Connection("Src", "y", "A", "u"), Connection("A", "y", "D", "u")],
        parameters={"A.gain": 2.0, "D.k": 0.5, "D.x0": 0.25},
        stop_time=1.0,
    )


def test_written_ssp_is_schema_valid_and_matches_fmpy_reader(fmus, tmp_path):
    from fmpy.ssp.ssd import find_components, read_ssd

    p = write_ssp(tmp_path / "s.ssp", small(fmus))
    ssd = read_ssd(str(p), validate=True)  # fmpy validates against its bundled schema
    comps = {c.name: c for c in find_components(ssd.system)}
    assert set(comps) == {"Src", "A", "D"}
    assert comps["A"].source == "resources/A.fmu"
    fm = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
          for c in ssd.system.connections}
    back = read_system(p)
    mine = {(c.start_element, c.start_connector, c.end_element, c.end_connector)
            for c in back.connections}
    assert fm == mine
    fparams = {}
    for c in comps.values():
        for b in c.parameterBindings:
            for ps in b.parameterValues:
                for q in ps.parameters:
                    fparams[f"{c.name}.{q.name}"] = float(q.value)
    assert fparams == back.parameters == {"A.gain": 2.0, "D.k": 0.5, "D.x0": 0.25}
    assert back.stop_time == 1.0 and back.start_time == 0.0
    assert back.connector_types["D.u"] == "Real"


def test_folder_and_archive_give_the_same_run(fmus, tmp_path):
    a = write_ssp(tmp_path / "s.ssp", small(fmus))
    f = write_ssp(tmp_path / "folder", small(fmus))
    assert (f / "SystemStructure.ssd").is_file()
    ra = Master(a, step=0.01).run()
    rf = Master(f, step=0.01).run()
    rs = Master(f / "SystemStructure.ssd", step=0.01).run()
    assert ra.ok and len(ra.data) == 101
    assert np.array_equal(ra.data, rf.data) and np.array_equal(ra.data, rs.data)


def test_ssv_parameter_files_and_system_level_precedence(fmus, tmp_path):
    f = write_ssp(tmp_path / "folder", small(fmus))
    ssd = (f / "SystemStructure.ssd").read_text()
    ssv = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
  version="1.0" name="overrides">
  <ssv:Parameters>
    <ssv:Parameter name="A.gain"><ssv:Real value="3.0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""
    (f / "resources" / "over.ssv").write_text(ssv)
    binding = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/over.ssv"/>'
               "</ssd:ParameterBindings>")
    ssd = ssd.replace("<ssd:Elements>", binding + "<ssd:Elements>", 1)
    (f / "SystemStructure.ssd").write_text(ssd)
    validate_ssd_bytes(ssd.encode())
    s = read_system(f)
    assert s.parameters["A.gain"] == 3.0 and s.parameters["D.k"] == 0.5


def test_libcosim_runs_the_ssp_like_jacobi(fmus, tmp_path):
    p = write_ssp(tmp_path / "s.ssp", small(fmus))
    h = 0.01
    r = Master(p, step=h, algorithm="jacobi").run()
    names = ["Src.y", "A.y", "D.x"]
    lc = run_libcosim(p, h, 1.0, names)
    for n in names:
        np.testing.assert_allclose(lc[n], r.data[n][1:], rtol=0, atol=1e-12, err_msg=n)
    # and Gauss-Seidel differs (no delay on the feedthrough link)
    g = Master(p, step=h).run()
    assert not np.allclose(g.data["D.x"], r.data["D.x"])
