// The nine parameters of a version and their comparison with the version in force.

/** Parameter names in the API's order, with units. */
export const NAMES = ["b1", "b2", "b3", "D11", "D22", "D33", "D12", "D13", "D23"];
export const UNITS = ["nT", "nT", "nT", "", "", "", "", "", ""];

/** The nine values of a version body. */
export function values(v) {
  const d = v.d;
  return [v.bias[0], v.bias[1], v.bias[2], d[0][0], d[1][1], d[2][2], d[0][1], d[0][2], d[1][2]];
}

/** Per parameter Δ = v − ref and Δ/σ with σ = √(σ_v² + σ_ref²) (σ = 3σ/3); null without ref. */
export function compare(v, ref) {
  if (!ref || ref.version === v.version) return null;
  const a = values(v);
  const b = values(ref);
  return NAMES.map((_, i) => {
    const sv = (v.sigma3[i] || 0) / 3;
    const sr = (ref.sigma3[i] || 0) / 3;
    const sigma = Math.hypot(sv, sr);
    const delta = a[i] - b[i];
    return { delta, units: sigma > 0 ? delta / sigma : null };
  });
}
