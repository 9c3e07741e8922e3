"""report.md of `tendonsim reproduce`, the parts both mechanisms share: the figure table (each figure beside the
document's, its tolerance, verdict and basis), the report's head, and the calibrations' hold-out section."""

from tendonsim import verdicts

fmt = verdicts.fmt
CRITERIA = verdicts.CRITERIA
judged, basis_counts, basis_line = verdicts.judged, verdicts.basis_counts, verdicts.basis_line
_pairs, _finite = verdicts.pairs, verdicts.finite


def pct(v):
  if v is None:
    return "-"
  if isinstance(v, (list, tuple)):
    return ", ".join(pct(x) for x in v)
  return f"{100 * v:+.1f} %"


def _diff(g):
  c = CRITERIA.get(g["id"])
  if c is not None and c.kind == "abs":
    return ", ".join(f"{s - d:+.3g}" if _finite(s) else "-" for s, d in _pairs(g))
  return pct(g["rel_diff"])


def _basis_cell(g) -> str:
  """predicted, construction, or fitted with the parameters fitted on the row's data."""
  if g.get("basis") == "fitted":
    return "fitted: " + "; ".join(", ".join(e["parameters"]) for e in g["fitted_on"])
  return g.get("basis") or "-"


def figure_table(figures) -> str:
  lines = ["| id | quantity | units | document | sim | difference | tolerance | verdict | basis | why this tolerance |",
           "|---|---|---|---|---|---|---|---|---|---|"]
  counts = {"met": 0, "missed": 0}
  for f in figures:
    if f["id"].endswith(".bode"):
      continue
    g = f if "verdict" in f else judged(f)
    tol = g["tolerance"]["text"] if g["tolerance"] else "-"
    if g["verdict"]:
      counts[g["verdict"]] += 1
    lines.append(f"| {g['id']} | {g['quantity']} | {g['units']} | {g['document']} | {fmt(g['sim'])} | {_diff(g)} "
                 f"| {tol} | {g['verdict'] or 'not judged'} | {_basis_cell(g)} "
                 f"| {g['tolerance']['why'] if g['tolerance'] else '-'} |")
  lines += ["", f"{counts['met']} met, {counts['missed']} missed. By basis: {basis_line(figures)}"]
  return "\n".join(lines)


def report(meta, sections) -> str:
  head = ["# tendonsim reproduce", "",
          f"- version {meta['version']}, commit {meta['git_commit']}",
          "- parameter sets: " + ", ".join(f"{m} `{v['name']}` (hash {v['hash']})" for m, v in meta["params"]["by_mechanism"].items())
          + f", seed {meta['seed']}",
          f"- JAX {meta['jax']} on {meta['device']}, float64: {meta['x64']}",
          "- wall time: " + ", ".join(f"{k} {v:.1f} s" for k, v in meta["wall_time_s"].items())]
  if "basis_line" in meta:
    head.append("- judged rows by basis (predicted: no parameter fitted on the figure's data; fitted: see the "
                "table's basis column; construction: true for any parameters): " + meta["basis_line"])
  head += meta.get("calibration_lines", [])
  head.append("")
  return "\n".join(head + sections) + "\n"


def _err(v, kind) -> str:
  return "-" if v is None else (f"{100 * v:.1f} %" if kind == "rel" else f"{v:.3f}")


def calibration_lines(crossval: dict) -> list[str]:
  """The summary's lines on each calibration: its chi^2 test (a rejection stated as one) and the held-out rows
  its hold-out run misses."""
  out = []
  for mech, cv in crossval.items():
    f = cv["full_fit"]
    test = (f"chi^2/dof {f['chi2'] / f['dof']:.2f} on {f['dof']} dof, p = {f['p_value']:.3g}"
            if f["dof"] else "no chi^2 test")
    rejected = f["p_value"] is not None and f["p_value"] < 0.05
    missed = sorted({r["row"] for r in cv["table"] if r["held_out_verdict"] == "missed"})
    out.append(f"- {mech} calibration on {', '.join(cv['bench'])}: {test}"
               + (" (the fit's own statistics reject its model at 5 %; chi^2 by bench figure: "
                  + ", ".join(f"{fig} {sum(f['misfit'][r]['chi2'] for r in rows):.1f}"
                              for fig, rows in cv["bench"].items()) + ")" if rejected else "")
               + f"; leave-one-figure-out, {len(missed)} of {len({r['row'] for r in cv['table']})} rows missed when held out"
               + (f" ({', '.join(missed)})" if missed else "") + " (crossval.json)")
    line = _held_out_line(mech, cv.get("held_out", []))
    if line:
      out.append(line)
  return out


def _held_out_line(mech: str, entries: list) -> str:
  """The summary's line on the entries fitted on one figure each: how many of their rows the held-out value
  meets, and the entries with no held-out value."""
  runs = [e for e in entries if e.get("how") == "run"]
  if not runs:
    return ""
  pairs = [(rid, r) for e in runs for rid, r in e["rows"].items()]
  ran = [(rid, r) for rid, r in pairs if "held_out" in r]
  missed = [rid for rid, r in ran if r["held_out"]["verdict"] == "missed"]
  none = [", ".join(e["parameters"]) for e in entries if e.get("how") == "none" and e["rows"]]
  if not ran:
    return f"- {mech} hold-out of its other fits: not run ({runs[0].get('not_run', '-')})"
  return (f"- {mech} hold-out of its other fits (each at its documented or design value, crossval.json `held_out`): "
          f"{len(ran) - len(missed)} of {len(ran)} rows met" + (f", missed: {', '.join(missed)}" if missed else "")
          + (f"; no held-out value: {'; '.join(none)}" if none else ""))


def crossval_section(crossval: dict) -> str:
  """The hold-out table: per fold and held-out row, the error at the full calibration and at the refit without
  the fold's figure."""
  out = ["## Calibration hold-out (crossval.json)", "",
         "Each bench figure of a calibration held out in turn: the calibration refitted from the design set on the "
         "remaining bench data alone, and the held-out rows predicted. A parameter the remaining data do not "
         "determine keeps its design value (last column). Error: the row's criterion's quantity (relative "
         "rows: max |sim - doc| / |doc|; absolute rows: max |sim - doc|).", "",
         "| mechanism | held out | row | tolerance | fitted error | held-out error | at design values |",
         "|---|---|---|---|---|---|---|"]
  for mech, cv in crossval.items():
    for r in cv["table"]:
      kind = "rel" if "/ |doc|" in r["quantity"] else "abs"
      tol = f"+-{100 * r['tolerance']:g} %" if kind == "rel" else f"+-{r['tolerance']:g}"
      out.append(f"| {mech} | {r['held_out']} ({r['level']}) | {r['row']} | {tol} | "
                 f"{_err(r['fitted_error'], kind)} ({r['fitted_verdict']}) | "
                 f"{_err(r['held_out_error'], kind)} ({r['held_out_verdict']}) | "
                 f"{', '.join(r['undetermined']) or '-'} |")
  for mech, cv in crossval.items():
    if cv["open"]:
      out.append("")
      out.append(f"{mech}: " + ", ".join(f"{k} = {v:g}" for k, v in cv["open"].items())
                 + " is set before every fit (not from the bench data) and is not cross-validated.")
    out.append(f"{mech}: {cv['not_in_crossval']}.")
  return "\n".join(out + [""] + held_out_table(crossval))


def _held_err(r: dict | None) -> str:
  if r is None:
    return "-"
  v, kind = r["value"], r["kind"]
  text = "-" if v is None else (f"{100 * v:.1f} %" if kind == "rel" else f"x{v:.3g}" if kind == "factor" else f"{v:.4g}")
  return f"{text} ({r['verdict']})"


def held_out_table(crossval: dict) -> list[str]:
  """The other calibration entries: per fitted row, its error at the fit and at the held-out value (the
  criterion's quantity: relative rows max |sim - doc| / |doc|, absolute rows max |sim - doc|, factor rows the
  largest factor, bounds the simulated value), the held-out value and its source; the entries without one and
  why."""
  out = ["### The other fits held out (crossval.json `held_out`)", "",
         "Each of these parameters is fitted on one figure, so leaving that figure out leaves no data to fit it: its "
         "rows are run once at the value the documents give, or the design set's where they give none (each "
         "value's source below the table), and judged by the row's own criterion.", "",
         "| mechanism | held out | row | tolerance | fitted | held out | held-out value |",
         "|---|---|---|---|---|---|---|"]
  notes = []
  for mech, cv in crossval.items():
    for e in cv.get("held_out", []):
      name = ", ".join(e["parameters"])
      if e.get("how") == "none" and e["rows"]:
        notes.append(f"- {mech} {name} ({', '.join(e['rows'])}): no held-out value: {e['why']}")
      if e.get("how") != "run":
        continue
      value = ", ".join([f"{k} {v:g}" for k, v in e.get("value", {}).items()]
                        + [f"{k} = the set's {v}" for k, v in e.get("from", {}).items()])
      notes.append(f"- {mech} {name} held out at {value}: {e['source']}"
                   + (f". Not run: {e['not_run']}" if e.get("not_run") else
                      f". Cost {e['seconds']:.0f} s" if e.get("seconds") is not None else ""))
      for rid, r in e["rows"].items():
        c = CRITERIA[rid]
        tol = {"rel": f"+-{100 * c.value:g} %", "abs": f"+-{c.value:g}", "factor": f"x{c.value:g}",
               "max": f"< {c.value:g}", "min": f">= {c.value:g}"}[c.kind]
        out.append(f"| {mech} | {name} | {rid} | {tol} | {_held_err(r.get('fitted'))} | {_held_err(r.get('held_out'))} "
                   f"| {value} |")
  return out + [""] + notes + [""]

