//! `shaders/philox.wgsl` run on its own, to test the GPU generator against the Random123
//! known-answer vectors and against the CPU twin (`crate::rng`) bit for bit.

use super::context::Gpu;
use super::layout::PHILOX;
use crate::error::{Error, Result};
use wgpu::util::DeviceExt;

const ENTRY: &str = r#"
@group(0) @binding(0) var<storage, read> keys: array<vec2<u32>>;
@group(0) @binding(1) var<storage, read> counters: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> words: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read_write> units: array<vec4<f32>>;

@compute @workgroup_size(64)
fn draw(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&counters) {
        return;
    }
    let w = philox4x32_10(counters[i], keys[i]);
    words[i] = w;
    units[i] = vec4<f32>(unit_signed(w.x), unit_signed(w.y), unit_signed(w.z), unit_signed(w.w));
}
"#;

/// The words of each draw and their unit variates.
pub type Draws = (Vec<[u32; 4]>, Vec<[f32; 4]>);

/// Philox4x32-10 of each (counter, key) on the device, and the unit variates of its words.
pub fn draw(gpu: &Gpu, counters: &[[u32; 4]], keys: &[[u32; 2]]) -> Result<Draws> {
    if counters.is_empty() || counters.len() != keys.len() {
        return Err(Error::input(
            "philox draw: one key per counter, at least one",
        ));
    }
    let device = &gpu.device;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("philox.wgsl"),
        source: wgpu::ShaderSource::Wgsl(format!("{PHILOX}\n{ENTRY}").into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("philox"),
        layout: None,
        module: &module,
        entry_point: Some("draw"),
        compilation_options: Default::default(),
        cache: None,
    });
    let input = |label: &str, bytes: &[u8]| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytes,
            usage: wgpu::BufferUsages::STORAGE,
        })
    };
    let keys_buf = input("keys", bytemuck::cast_slice(keys));
    let counters_buf = input("counters", bytemuck::cast_slice(counters));
    let bytes = (16 * counters.len()) as u64;
    let output = |label: &str| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    };
    let (words_buf, units_buf) = (output("words"), output("units"));
    let staging = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("philox staging"),
        size: 2 * bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: keys_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: counters_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: words_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: units_buf.as_entire_binding(),
            },
        ],
    });
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: None,
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups((counters.len() as u32).div_ceil(64), 1, 1);
    }
    enc.copy_buffer_to_buffer(&words_buf, 0, &staging, 0, bytes);
    enc.copy_buffer_to_buffer(&units_buf, 0, &staging, bytes, bytes);
    let idx = gpu.queue.submit([enc.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("the philox shader was refused: {e}")));
    }
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(idx),
            timeout: Some(std::time::Duration::from_secs(60)),
        })
        .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
    match rx.recv() {
        Ok(Ok(())) => {}
        _ => return Err(Error::Gpu("philox results never came back".into())),
    }
    let view = slice
        .get_mapped_range()
        .map_err(|e| Error::Gpu(format!("cannot read results back: {e}")))?;
    let n = counters.len();
    let words: Vec<[u32; 4]> = bytemuck::cast_slice(&view[..16 * n]).to_vec();
    let units: Vec<[f32; 4]> = bytemuck::cast_slice(&view[16 * n..]).to_vec();
    Ok((words, units))
}
