//! A human-readable summary of a blob: metadata, one line per layer (op, precision, activation,
//! geometry, shapes, parameters, MACs) and the arena sizes.

use std::fmt::Write;

use dsn_core::{Model, Op, NO_TENSOR};

fn shape(m: &Model<'_>, t: u16) -> String {
    if t == NO_TENSOR {
        return String::new();
    }
    match m.tensor(t as usize) {
        Ok(d) => format!("{}x{}x{}", d.dims[0], d.dims[1], d.dims[2]),
        Err(_) => "?".into(),
    }
}

/// Formats the summary.
pub fn summary(m: &Model<'_>) -> String {
    let mut s = String::new();
    let meta = m.meta();
    let h = m.header();
    let i = meta.intrinsics;
    let _ = writeln!(s, "dsn blob v{}  {} bytes  crc32 {:#010x}", h.version, h.total_len, h.crc32);
    let _ = writeln!(s, "input      {}x{}x{} RGB in [0, 1]", meta.input_height, meta.input_width, meta.input_channels);
    let _ = writeln!(s, "intrinsics fx {} fy {} cx {} cy {} (pixels)", i.fx, i.fy, i.cx, i.cy);
    let _ = writeln!(s, "disparity  sigmoid(x) * {} + {} (1/mm)", meta.disp_a, meta.disp_b);
    let _ = writeln!(s, "pose scale {:?} (rad, rad, rad, mm, mm, mm)", meta.pose_scale);
    let stated = |v: u64| if v == 0 { " (not stated)" } else { "" };
    let _ = writeln!(
        s,
        "training frame spacing {} us{}, largest trained frame stride {}{}",
        meta.frame_interval_us_or_default(),
        stated(u64::from(meta.frame_interval_us)),
        meta.max_stride_or_default(),
        stated(u64::from(meta.max_stride))
    );
    let _ = writeln!(s, "state      {} tensors", meta.state_count);
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>3}  {:<24} {:<15} {:<5} {:<10} {:>3} {:>2} {:>2}  {:<26} {:<11} {:>10} {:>14}",
        "#", "name", "op", "prec", "act", "k", "s", "p", "inputs", "output", "params", "MACs"
    );
    for li in 0..m.layer_count() {
        let Ok(l) = m.layer(li) else { continue };
        let ins: Vec<String> = l.inputs.iter().filter(|&&t| t != NO_TENSOR).map(|&t| shape(m, t)).collect();
        let out = if l.op == Op::ConvLstm { format!("{} (h, c)", shape(m, l.outputs[0])) } else { shape(m, l.outputs[0]) };
        let _ = writeln!(
            s,
            "{:>3}  {:<24} {:<15} {:<5} {:<10} {:>3} {:>2} {:>2}  {:<26} {:<11} {:>10} {:>14}",
            li,
            truncate(m.layer_name(li), 24),
            l.op.name(),
            l.precision.name(),
            l.act.name(),
            l.kernel,
            l.stride,
            l.pad,
            ins.join(" + "),
            out,
            m.layer_params(li),
            m.layer_macs(li)
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "layers      {}", m.layer_count());
    let _ = writeln!(s, "parameters  {}", m.params());
    let _ = writeln!(s, "MACs/frame  {} ({:.3} G)", m.macs(), m.macs() as f64 / 1e9);
    let _ = writeln!(s, "arena       persistent {} bytes, scratch {} bytes, tensors {} bytes", m.persistent_len(), m.scratch_len(), m.tensor_arena_len());
    let _ = writeln!(
        s,
        "            kernel scratch {} bytes per part on this target, one part {} bytes",
        dsn_core::kernels::tier::MAX_SCRATCH_BYTES,
        m.arena_len()
    );
    s
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let tail: String = s.chars().rev().take(n - 1).collect::<Vec<_>>().into_iter().rev().collect();
        format!("~{tail}")
    }
}
