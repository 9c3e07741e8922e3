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
  return out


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
  return "\n".join(out + [""])

