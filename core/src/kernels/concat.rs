//! Channel concat of float tensors: a copy, the same for f32 and f16. (int8 concat requantizes each
//! input onto the output's grid: [`super::int8::concat_i8`].)

/// `out[y, x, :] = [a[y, x, :], b[y, x, :]]` for `pixels` pixels, `a` with `ca` and `b` with `cb`
/// channels, elements of any plain type (f32, f16, i8).
pub fn concat<T: Copy>(a: &[T], ca: usize, b: &[T], cb: usize, pixels: usize, out: &mut [T]) -> Result<(), super::ShapeError> {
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

/// [`concat()`] on f32 tensors.
pub fn concat_f32(a: &[f32], ca: usize, b: &[f32], cb: usize, pixels: usize, out: &mut [f32]) -> Result<(), super::ShapeError> {
    concat(a, ca, b, cb, pixels, out)
}
