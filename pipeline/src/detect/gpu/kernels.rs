//! The six detection kernels, one struct each owning its pipeline and
//! bind group layout, built once per device.

use std::borrow::Cow;

/// Declarations every kernel shares, prepended to each.
pub(crate) const COMMON_WGSL: &str = include_str!("../../../../shaders/detect_common.wgsl");
/// Kernel 1: classification and run extraction.
pub(crate) const CLASSIFY_RUNS_WGSL: &str =
    include_str!("../../../../shaders/detect_classify_runs.wgsl");
/// Kernel 2: union of touching runs (with the shared union-find forest).
pub(crate) const MERGE_RUNS_WGSL: &str = concat!(
    include_str!("../../../../shaders/detect_union_find.wgsl"),
    include_str!("../../../../shaders/detect_merge_runs.wgsl")
);
/// Kernel 3: path flattening and blob record allocation (likewise).
pub(crate) const ROOTS_WGSL: &str = concat!(
    include_str!("../../../../shaders/detect_union_find.wgsl"),
    include_str!("../../../../shaders/detect_roots.wgsl")
);
/// Kernel 4: moments and bounding boxes (with the shared 64-bit words).
pub(crate) const ACCUMULATE_WGSL: &str = concat!(
    include_str!("../../../../shaders/detect_wide.wgsl"),
    include_str!("../../../../shaders/detect_accumulate.wgsl")
);
/// Kernels 5 and 6: sub-cell levels and edge weights (likewise).
pub(crate) const SUBCELL_WGSL: &str = concat!(
    include_str!("../../../../shaders/detect_wide.wgsl"),
    include_str!("../../../../shaders/detect_subcell.wgsl")
);

/// The compiled source of a kernel: the shared declarations, then its own.
pub(crate) fn kernel_source(kernel: &str) -> String {
    format!("{COMMON_WGSL}\n{kernel}")
}

/// How a kernel binds one buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Binding {
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    ReadWrite,
}

use Binding::{Read, ReadWrite};

/// Pipeline and layout; what every kernel struct holds.
#[derive(Debug)]
struct Compiled {
    label: &'static str,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl Compiled {
    /// `bindings[i]` is how the kernel binds binding i.
    fn new(
        device: &wgpu::Device,
        label: &'static str,
        source: &str,
        entry_point: &str,
        bindings: &[Binding],
    ) -> Self {
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .enumerate()
            .map(|(index, &binding)| wgpu::BindGroupLayoutEntry {
                binding: index as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: binding == Read },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(label),
            entries: &entries,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(Cow::Owned(kernel_source(source))),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: Default::default(),
            cache: None,
        });
        Self { label, pipeline, layout }
    }

    fn bind_group(&self, device: &wgpu::Device, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(binding, buffer)| wgpu::BindGroupEntry {
                binding: binding as u32,
                resource: buffer.as_entire_binding(),
            })
            .collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.label),
            layout: &self.layout,
            entries: &entries,
        })
    }

    fn dispatch(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        bind_group: &wgpu::BindGroup,
        x: u32,
        y: u32,
    ) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// The buffers the kernels read and write, by role.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KernelBuffers<'a> {
    /// `array<Camera>`, per frame set.
    pub cameras: &'a wgpu::Buffer,
    /// The uploaded chunks and their count, per frame set.
    pub planes: &'a wgpu::Buffer,
    /// The colour table's bytes.
    pub table: &'a wgpu::Buffer,
    /// Runs, one slot per cell.
    pub runs: &'a wgpu::Buffer,
    /// Union-find parents, one per run slot.
    pub parent: &'a wgpu::Buffer,
    /// Runs per chunk, cleared before each frame set.
    pub chunk_runs: &'a wgpu::Buffer,
    /// Blob record of each root slot.
    pub blob_of_slot: &'a wgpu::Buffer,
    /// The compacted blob table.
    pub blobs: &'a wgpu::Buffer,
    /// Records taken (may exceed the table's capacity).
    pub blob_count: &'a wgpu::Buffer,
}

/// Kernel 1: classifies the uploaded chunks' cells and cuts them into runs.
#[derive(Debug)]
pub(crate) struct ClassifyRunsKernel(Compiled);

impl ClassifyRunsKernel {
    pub fn new(device: &wgpu::Device) -> Self {
        let bindings = [Read, Read, ReadWrite, ReadWrite, ReadWrite, Read];
        Self(Compiled::new(
            device,
            "detect classify_runs",
            CLASSIFY_RUNS_WGSL,
            "classify_runs",
            &bindings,
        ))
    }

    pub fn bind_group(&self, device: &wgpu::Device, b: &KernelBuffers<'_>) -> wgpu::BindGroup {
        self.0.bind_group(device, &[b.cameras, b.planes, b.runs, b.parent, b.chunk_runs, b.table])
    }
}

/// Kernel 2: unions runs with the touching runs left and above.
#[derive(Debug)]
pub(crate) struct MergeRunsKernel(Compiled);

impl MergeRunsKernel {
    pub fn new(device: &wgpu::Device) -> Self {
        let bindings = [Read, Read, Read, ReadWrite, Read];
        Self(Compiled::new(device, "detect merge_runs", MERGE_RUNS_WGSL, "merge_runs", &bindings))
    }

    pub fn bind_group(&self, device: &wgpu::Device, b: &KernelBuffers<'_>) -> wgpu::BindGroup {
        self.0.bind_group(device, &[b.cameras, b.planes, b.runs, b.parent, b.chunk_runs])
    }
}

/// Kernel 3: flattens paths and allocates a record per blob.
#[derive(Debug)]
pub(crate) struct RootsKernel(Compiled);

impl RootsKernel {
    pub fn new(device: &wgpu::Device) -> Self {
        let bindings = [Read, Read, Read, ReadWrite, Read, ReadWrite, ReadWrite, ReadWrite];
        Self(Compiled::new(device, "detect roots", ROOTS_WGSL, "roots", &bindings))
    }

    pub fn bind_group(&self, device: &wgpu::Device, b: &KernelBuffers<'_>) -> wgpu::BindGroup {
        let buffers = [
            b.cameras,
            b.planes,
            b.runs,
            b.parent,
            b.chunk_runs,
            b.blob_of_slot,
            b.blobs,
            b.blob_count,
        ];
        self.0.bind_group(device, &buffers)
    }
}

/// Kernel 4: adds run moments and extents into the records.
#[derive(Debug)]
pub(crate) struct AccumulateKernel(Compiled);

impl AccumulateKernel {
    pub fn new(device: &wgpu::Device) -> Self {
        let bindings = [Read, Read, Read, Read, Read, Read, ReadWrite];
        Self(Compiled::new(device, "detect accumulate", ACCUMULATE_WGSL, "accumulate", &bindings))
    }

    pub fn bind_group(&self, device: &wgpu::Device, b: &KernelBuffers<'_>) -> wgpu::BindGroup {
        let buffers =
            [b.cameras, b.planes, b.runs, b.parent, b.chunk_runs, b.blob_of_slot, b.blobs];
        self.0.bind_group(device, &buffers)
    }
}

/// Kernels 5 (`levels`) and 6 (`fringe`): the sub-cell pass, bound as
/// kernel 4 is.
#[derive(Debug)]
pub(crate) struct SubcellKernel(Compiled);

impl SubcellKernel {
    pub fn new(device: &wgpu::Device, entry_point: &'static str) -> Self {
        let bindings = [Read, Read, Read, Read, Read, Read, ReadWrite];
        Self(Compiled::new(device, entry_point, SUBCELL_WGSL, entry_point, &bindings))
    }

    pub fn bind_group(&self, device: &wgpu::Device, b: &KernelBuffers<'_>) -> wgpu::BindGroup {
        let buffers =
            [b.cameras, b.planes, b.runs, b.parent, b.chunk_runs, b.blob_of_slot, b.blobs];
        self.0.bind_group(device, &buffers)
    }
}

/// All six kernels, and their bind groups for one set of buffers.
#[derive(Debug)]
pub(crate) struct Kernels {
    classify_runs: ClassifyRunsKernel,
    merge_runs: MergeRunsKernel,
    roots: RootsKernel,
    accumulate: AccumulateKernel,
    levels: SubcellKernel,
    fringe: SubcellKernel,
}

/// Bind groups of the six kernels over one set of buffers.
#[derive(Debug)]
pub(crate) struct KernelBindGroups([wgpu::BindGroup; 6]);

impl Kernels {
    pub fn new(device: &wgpu::Device) -> Self {
        Self {
            classify_runs: ClassifyRunsKernel::new(device),
            merge_runs: MergeRunsKernel::new(device),
            roots: RootsKernel::new(device),
            accumulate: AccumulateKernel::new(device),
            levels: SubcellKernel::new(device, "levels"),
            fringe: SubcellKernel::new(device, "fringe"),
        }
    }

    pub fn bind_groups(
        &self,
        device: &wgpu::Device,
        buffers: &KernelBuffers<'_>,
    ) -> KernelBindGroups {
        KernelBindGroups([
            self.classify_runs.bind_group(device, buffers),
            self.merge_runs.bind_group(device, buffers),
            self.roots.bind_group(device, buffers),
            self.accumulate.bind_group(device, buffers),
            self.levels.bind_group(device, buffers),
            self.fringe.bind_group(device, buffers),
        ])
    }

    /// Records the six dispatches, `(x, y)` workgroups of chunks each.
    pub fn encode(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        groups: &KernelBindGroups,
        (x, y): (u32, u32),
    ) {
        let [classify, merge, roots, accumulate, levels, fringe] = &groups.0;
        self.classify_runs.0.dispatch(pass, classify, x, y);
        self.merge_runs.0.dispatch(pass, merge, x, y);
        self.roots.0.dispatch(pass, roots, x, y);
        self.accumulate.0.dispatch(pass, accumulate, x, y);
        self.levels.0.dispatch(pass, levels, x, y);
        self.fringe.0.dispatch(pass, fringe, x, y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::gpu::layout::{
        self, CELLS_PER_CHUNK, CHUNKS_PER_WORKGROUP, ENTRY_VEC4S, RECORD_WORDS,
    };
    use crate::detect::lut;

    fn parse_and_validate(name: &str, kernel: &str) -> naga::Module {
        let source = kernel_source(kernel);
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|error| panic!("{name}: {}", error.emit_to_string(&source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|error| panic!("{name}: {}", error.emit_to_string(&source)));
        module
    }

    /// The value of a `const NAME: u32` of a module.
    fn u32_constant(module: &naga::Module, name: &str) -> u32 {
        let (_, constant) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no constant {name}"));
        match module.global_expressions[constant.init] {
            naga::Expression::Literal(naga::Literal::U32(value)) => value,
            ref other => panic!("{name} is {other:?}"),
        }
    }

    #[test]
    fn every_kernel_parses_and_validates() {
        for (name, kernel, entry) in [
            ("classify_runs", CLASSIFY_RUNS_WGSL, "classify_runs"),
            ("merge_runs", MERGE_RUNS_WGSL, "merge_runs"),
            ("roots", ROOTS_WGSL, "roots"),
            ("accumulate", ACCUMULATE_WGSL, "accumulate"),
            ("levels", SUBCELL_WGSL, "levels"),
            ("fringe", SUBCELL_WGSL, "fringe"),
        ] {
            let module = parse_and_validate(name, kernel);
            let entry_point = module.entry_points.iter().find(|e| e.name == entry).expect(name);
            assert_eq!(entry_point.workgroup_size, [CHUNKS_PER_WORKGROUP, 1, 1], "{name}");
        }
    }

    #[test]
    fn shared_constants_match_the_host() {
        let module = parse_and_validate("classify_runs", CLASSIFY_RUNS_WGSL);
        assert_eq!(u32_constant(&module, "RECORD_WORDS"), RECORD_WORDS as u32);
        assert_eq!(u32_constant(&module, "CHUNKS_PER_WORKGROUP"), CHUNKS_PER_WORKGROUP);
        assert_eq!(u32_constant(&module, "ENTRY_VEC4S"), ENTRY_VEC4S as u32);
        assert_eq!(u32_constant(&module, "TABLE_Y_SHIFT"), 8 - lut::Y_BITS);
        assert_eq!(u32_constant(&module, "TABLE_UV_SHIFT"), 8 - lut::UV_BITS);
        assert_eq!(u32_constant(&module, "TABLE_UV_BITS"), lut::UV_BITS);
        assert_eq!(u32_constant(&module, "CELLS_PER_CHUNK"), CELLS_PER_CHUNK as u32);
        let module = parse_and_validate("subcell", SUBCELL_WGSL);
        use crate::detect::subcell;
        assert_eq!(u32_constant(&module, "MAX_REFINED_CELLS"), subcell::MAX_REFINED_CELLS);
        assert_eq!(u32_constant(&module, "DARKEST_BASE"), subcell::DARKEST_BASE);
        assert_eq!(u32_constant(&module, "RECORD_LEVELS"), layout::RECORD_LEVELS as u32);
        assert_eq!(u32_constant(&module, "RECORD_FINE"), layout::RECORD_FINE as u32);
        assert_eq!(u32_constant(&module, "RECORD_CHROMA"), layout::RECORD_CHROMA as u32);
        let i32_constant = |name: &str| {
            let (_, constant) =
                module.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name)).expect(name);
            match module.global_expressions[constant.init] {
                naga::Expression::Literal(naga::Literal::I32(value)) => value,
                ref other => panic!("{name} is {other:?}"),
            }
        };
        assert_eq!(i32_constant("MIN_CONTRAST"), subcell::MIN_CONTRAST);
        assert_eq!(i32_constant("WEIGHT_ONE"), subcell::WEIGHT_ONE as i32);
    }

    /// Size and member names of a struct of a module.
    fn struct_layout(module: &naga::Module, name: &str) -> (usize, Vec<String>) {
        let (_, ty) =
            module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).expect(name);
        let naga::TypeInner::Struct { ref members, span } = ty.inner else {
            panic!("{name} is a struct")
        };
        (span as usize, members.iter().map(|m| m.name.clone().unwrap_or_default()).collect())
    }

    #[test]
    fn the_camera_struct_matches_the_host() {
        let module = parse_and_validate("merge_runs", MERGE_RUNS_WGSL);
        let (size, names) = struct_layout(&module, "Camera");
        assert_eq!(size, std::mem::size_of::<super::super::layout::GpuCamera>());
        assert_eq!(
            names,
            ["cell_width", "cell_height", "chunks_per_row", "chunk_offset", "slot_offset"]
        );
    }
}
