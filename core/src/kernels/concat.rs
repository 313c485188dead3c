//! Channel concat, f32 reference.

/// `out[y, x, :] = [a[y, x, :], b[y, x, :]]` for `pixels` pixels, `a` with `ca` and `b` with `cb`
/// channels.
pub fn concat_f32(a: &[f32], ca: usize, b: &[f32], cb: usize, pixels: usize, out: &mut [f32]) -> Result<(), super::ShapeError> {
    super::ensure(a.len() == pixels * ca && b.len() == pixels * cb && out.len() == pixels * (ca + cb))?;
    if ca + cb == 0 {
        return Ok(());
    }
    for (p, o) in out.chunks_exact_mut(ca + cb).enumerate() {
        o[..ca].copy_from_slice(&a[p * ca..(p + 1) * ca]);
        o[ca..].copy_from_slice(&b[p * cb..(p + 1) * cb]);
    }
    Ok(())
}
