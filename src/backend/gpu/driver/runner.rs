//! One chunk on the device: the initial dispatch, the dispatches of many steps each, the
//! traces' samples, the readback and its checks.

use super::super::context::Gpu;
use super::super::kernel;
use super::super::layout::{Dims, Kernel};
use super::decode::AccView;
use super::device::Buffers;
use super::plan::Plan;
use super::{
    DISPATCH_TIMEOUT, GpuOptions, MAX_STEPS_PER_DISPATCH, ONCHIP_MIN_STEPS, SOFTWARE_LOOP_BUDGET,
};
use crate::error::{Error, Result};
use crate::metrics::{FieldSample, InstanceMetrics, Trace};
use crate::theory::Constants;

pub(super) struct Runner<'a> {
    pub(super) gpu: &'a Gpu,
    pub(super) plan: &'a Plan<'a>,
    pub(super) bufs: &'a Buffers,
    pub(super) init: &'a wgpu::ComputePipeline,
    pub(super) advance: &'a wgpu::ComputePipeline,
    pub(super) stride: usize,
    pub(super) table: Vec<f32>,
    pub(super) options: GpuOptions,
    /// Global traffic of the advance dispatches so far (kernel::dispatch_bytes), the
    /// node-updates they made, the most steps one advanced.
    pub(super) bytes: u64,
    pub(super) node_updates: u64,
    pub(super) max_rows: usize,
    /// Device time of the dispatches, init and advance (timestamp queries; None without them).
    pub(super) kernel_s: Option<f64>,
}

impl Runner<'_> {
    fn check(&self) -> Result<()> {
        match self.gpu.failure() {
            Some(f) => Err(Error::Gpu(f)),
            None => Ok(()),
        }
    }

    /// Uploads the table and the dims, runs one dispatch of `pipeline`, waits for it; `timed`:
    /// adds the pass's device time to `kernel_s` where the adapter has timestamp queries.
    fn dispatch(
        &mut self,
        pipeline: &wgpu::ComputePipeline,
        dims: Dims,
        rows: usize,
        timed: bool,
    ) -> Result<()> {
        let timer = self.bufs.timer.as_ref().filter(|_| timed);
        let q = &self.gpu.queue;
        self.plan
            .table(dims.first_step as usize, rows.max(1), &mut self.table);
        q.write_buffer(&self.bufs.table, 0, bytemuck::cast_slice(&self.table));
        q.write_buffer(&self.bufs.dims, 0, bytemuck::bytes_of(&dims));
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: timer.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.queries,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &self.bufs.bind, &[]);
            pass.dispatch_workgroups(
                (dims.count).div_ceil(self.plan.layout.group_instances()),
                1,
                1,
            );
        }
        if let Some(t) = timer {
            enc.resolve_query_set(&t.queries, 0..2, &t.resolved, 0);
            enc.copy_buffer_to_buffer(&t.resolved, 0, &t.read, 0, 16);
        }
        let idx = q.submit([enc.finish()]);
        self.wait(idx)?;
        if let Some(t) = timer {
            let ticks: Vec<u64> = self.map_read(&t.read, 16)?;
            let period = q.get_timestamp_period() as f64;
            let seconds = ticks[1].saturating_sub(ticks[0]) as f64 * period * 1e-9;
            *self.kernel_s.get_or_insert(0.0) += seconds;
        }
        Ok(())
    }

    fn wait(&self, idx: wgpu::SubmissionIndex) -> Result<()> {
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: Some(DISPATCH_TIMEOUT),
            })
            .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
        self.check()
    }

    /// Copies the first `words` words of `src` back to the host.
    fn read<T: bytemuck::Pod>(&self, src: &wgpu::Buffer, words: usize) -> Result<Vec<T>> {
        let bytes = (4 * words) as u64;
        let mut enc = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_buffer_to_buffer(src, 0, &self.bufs.staging, 0, bytes);
        let idx = self.gpu.queue.submit([enc.finish()]);
        self.wait(idx)?;
        self.map_read(&self.bufs.staging, bytes)
    }

    /// Maps the first `bytes` of a MAP_READ buffer whose copy was submitted, and reads them.
    fn map_read<T: bytemuck::Pod>(&self, buf: &wgpu::Buffer, bytes: u64) -> Result<Vec<T>> {
        let slice = buf.slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(DISPATCH_TIMEOUT),
            })
            .map_err(|e| Error::Gpu(format!("waiting for the device: {e}")))?;
        self.check()?;
        match rx.recv_timeout(DISPATCH_TIMEOUT) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(Error::Gpu(format!("cannot read results back: {e}"))),
            Err(_) => return Err(Error::Gpu("results never came back".into())),
        }
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu(format!("cannot read results back: {e}")))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        buf.unmap();
        Ok(out)
    }

    pub(super) fn chunk(
        &mut self,
        first: usize,
        count: usize,
    ) -> Result<(Vec<InstanceMetrics>, Vec<Trace>)> {
        let plan = self.plan;
        let batch = plan.batch;
        let l = &plan.layout;
        let stride = self.stride;
        let q = &self.gpu.queue;
        // the theorem constants of every instance, once, in parallel: the coefficients' C~_i
        // and pair terms, and the decoding of the check's report
        use rayon::prelude::*;
        let constants: Vec<Option<Constants>> = (0..count)
            .into_par_iter()
            .map(|lane| plan.constants(first + lane))
            .collect();
        q.write_buffer(
            &self.bufs.coef,
            0,
            bytemuck::cast_slice(&plan.coefficients(first, count, stride, &constants)),
        );
        let base = plan.dims(stride, first, count);
        let acc_words = l.acc_words as usize * stride;
        let state_words = l.state_slots as usize * stride;
        let tr = &batch.trace;
        let traced: Vec<usize> = tr
            .instances
            .iter()
            .filter(|&&i| tr.every > 0 && i >= first && i < first + count)
            .map(|&i| i - first)
            .collect();
        let mut traces: Vec<Trace> = traced
            .iter()
            .map(|&lane| Trace {
                instance: first + lane,
                ..Trace::default()
            })
            .collect();
        // the traced instances whose check runs: their samples carry the bounds (as the CPU's)
        let with_bounds: Vec<bool> = traced
            .iter()
            .map(|&lane| constants[lane].is_some())
            .collect();
        self.dispatch(self.init, base, 1, true)?;
        if !traced.is_empty() {
            self.sample(&traced, &with_bounds, &mut traces, 0)?;
        }

        let steps = batch.grid.steps;
        let m = l.m as u64;
        let per_step = count as u64 * (3 * l.n as u64 + 1) * m;
        let target: u64 = if self.gpu.adapter.is_hardware() {
            2_000_000_000
        } else {
            200_000_000
        };
        let mut seg = (target / per_step.max(1)).clamp(1, MAX_STEPS_PER_DISPATCH as u64) as usize;
        if l.kernel == Kernel::OnChip && self.gpu.adapter.is_hardware() {
            // the on-chip variant moves the state through global memory once per dispatch:
            // enough steps to amortise it (under 2 B per node-update from 16 steps)
            seg = seg.max(ONCHIP_MIN_STEPS);
        }
        if !self.gpu.adapter.is_hardware() && !self.options.no_software_cap {
            // software adapters: keep an invocation under llvmpipe's 65535 loop iterations
            seg = seg.min((SOFTWARE_LOOP_BUDGET / l.loop_iterations_per_step()).max(1) as usize);
        }
        if let Some(s) = self.options.steps_per_dispatch {
            seg = seg.min(s.max(1));
        }
        let mut step = 1;
        while step <= steps {
            let mut rows = seg.min(steps + 1 - step);
            if !traced.is_empty() {
                // end the dispatch at the next sampled step
                let next = step.next_multiple_of(tr.every);
                rows = rows.min(next + 1 - step);
            }
            let last = step + rows - 1;
            let sampled = !traced.is_empty() && last.is_multiple_of(tr.every);
            let dims = Dims {
                first_step: step as u32,
                steps: rows as u32,
                // the bounds of a sampled step, which ends the dispatch
                bounds_step: if sampled { last as u32 } else { u32::MAX },
                ..base
            };
            self.dispatch(self.advance, dims, rows, true)?;
            self.bytes += kernel::dispatch_bytes(l, rows as u64) * count as u64;
            self.node_updates += per_step * rows as u64;
            self.max_rows = self.max_rows.max(rows);
            step += rows;
            if sampled {
                self.sample(&traced, &with_bounds, &mut traces, last)?;
            }
        }
        let acc: Vec<f32> = self.read(&self.bufs.acc, acc_words)?;
        let state: Vec<u32> = self.read(&self.bufs.state, state_words)?;
        let bad = l.state.bad_step;
        if let Some(lane) = (0..count).find(|&lane| state[bad * stride + lane] != 0) {
            let step = state[bad * stride + lane] as usize;
            return Err(Error::NonFinite {
                instance: first + lane,
                t: step as f64 * plan.sh.t0_dt,
                step,
            });
        }
        let init_done = l.state.init_done;
        if let Some(lane) = (0..count).find(|&lane| state[init_done * stride + lane] != 1) {
            return Err(Error::Gpu(format!(
                "instance {}: the adapter did not finish the initial dispatch and reported no \
                 error (a driver limit on shader run time or loop iterations; try a coarser grid)",
                first + lane
            )));
        }
        let done = l.state.steps_done;
        if let Some(lane) = (0..count).find(|&lane| state[done * stride + lane] as usize != steps) {
            return Err(Error::Gpu(format!(
                "instance {}: the adapter ran {} of {steps} steps and stopped without an error \
                 (a driver limit on shader run time or loop iterations); \
                 try fewer steps per dispatch",
                first + lane,
                state[done * stride + lane]
            )));
        }
        let view = AccView {
            acc: &acc,
            state: &state,
            layout: l,
            stride,
            n: plan.sh.n,
        };
        let t_end = steps as f64 * plan.sh.t0_dt;
        // decoding is per instance (the theorem constants, the check's report): in parallel,
        // off the device's critical path between chunks
        let metrics = constants
            .into_par_iter()
            .enumerate()
            .map(|(lane, k)| view.metrics(plan, lane, k, t_end))
            .collect();
        Ok((metrics, traces))
    }

    /// Appends the traced instances' snapshot (and profiles) at `step`, and where
    /// `with_bounds` their theorem bounds (NaN before the check's first step, as the CPU's).
    fn sample(
        &self,
        traced: &[usize],
        with_bounds: &[bool],
        traces: &mut [Trace],
        step: usize,
    ) -> Result<()> {
        let plan = self.plan;
        let l = &plan.layout;
        let stride = self.stride;
        let acc: Vec<f32> = self.read(&self.bufs.acc, l.acc_words as usize * stride)?;
        let view = AccView {
            acc: &acc,
            state: &[],
            layout: l,
            stride,
            n: plan.sh.n,
        };
        let t = step as f64 * plan.sh.t0_dt;
        for (k, &lane) in traced.iter().enumerate() {
            traces[k].samples.push(view.snapshot(lane, t));
            if with_bounds[k] {
                traces[k].bounds.push(if step as u32 >= plan.check_from {
                    view.bounds(lane)
                } else {
                    crate::theory::check::Bounds::none(plan.sh.n)
                });
            }
        }
        if plan.batch.trace.fields {
            let (n, nodes) = (plan.sh.n, l.nodes() as usize);
            let nf = 2 * n + 1;
            let dr: Vec<f32> = self.read(&self.bufs.dr, nodes * nf * stride)?;
            let qh: Vec<f32> = self.read(&self.bufs.qh, nodes * n * stride)?;
            for (k, &lane) in traced.iter().enumerate() {
                let at = |j: usize, f: usize| dr[(j * nf + f) * stride + lane];
                let mut fields = Vec::with_capacity((3 * n + 1) * nodes);
                fields.extend((0..nodes).map(|j| at(j, 0) as f64));
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| at(j, 1 + i) as f64));
                }
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| (at(j, 1 + i) - at(j, 1 + n + i)) as f64));
                }
                for i in 0..n {
                    fields.extend((0..nodes).map(|j| qh[(j * n + i) * stride + lane] as f64));
                }
                traces[k].fields.push(FieldSample { t, fields });
            }
        }
        Ok(())
    }
}
