//! The GPU's physical reorder of every particle array by cell (shaders/reorder.wgsl), the twin of
//! `Particles::permute` as `CpuStepper::reorder` uses it: same steps, same order (the binning's cell
//! lists), so both steppers keep their arrays in one order and sum contacts alike.

use super::context::{GpuContext, dispatch};
use super::shaders::REORDER;

/// One array to reorder: rows of `words_per_row` u32 gathered from a source buffer into another,
/// copied back over the source unless the two are a ping-pong pair (the caller swaps their roles).
pub struct RowGather {
    bind: wgpu::BindGroup,
    words_per_row: u32,
    copy_back: Option<(wgpu::Buffer, wgpu::Buffer)>,
}

pub struct GpuReorder {
    pipeline: wgpu::ComputePipeline,
}

impl GpuReorder {
    pub fn new(ctx: &GpuContext) -> Self {
        GpuReorder { pipeline: ctx.pipeline("reorder.wgsl", REORDER, "gather_rows") }
    }

    /// A gather of `source` by `order` (the binning's cell items) into `gathered`, with the row
    /// count of `params`; with `copy_back` the result is copied over `source` again.
    #[allow(clippy::too_many_arguments)]
    pub fn gather(
        &self,
        ctx: &GpuContext,
        params: &wgpu::Buffer,
        order: &wgpu::Buffer,
        source: &wgpu::Buffer,
        gathered: &wgpu::Buffer,
        words_per_row: u32,
        copy_back: bool,
    ) -> RowGather {
        let shape = ctx.uniform("reorder shape", &[words_per_row, 0, 0, 0]);
        RowGather {
            bind: ctx.bind(&self.pipeline, &[params, &shape, order, source, gathered]),
            words_per_row,
            copy_back: copy_back.then(|| (gathered.clone(), source.clone())),
        }
    }

    /// Records the reorder of `rows` rows of every array in `gathers`.
    pub fn record(&self, encoder: &mut wgpu::CommandEncoder, gathers: &[RowGather], rows: u32) {
        for g in gathers {
            let words = rows * g.words_per_row;
            dispatch(encoder, &self.pipeline, &g.bind, words);
            if let Some((gathered, source)) = &g.copy_back {
                encoder.copy_buffer_to_buffer(gathered, 0, source, 0, words as u64 * 4);
            }
        }
    }
}
