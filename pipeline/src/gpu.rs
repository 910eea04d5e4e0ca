//! The wgpu device every GPU stage shares: adapter choice, device creation
//! and health.
//!
//! wgpu's default handlers panic on a validation error and ignore a lost
//! device; [`GpuContext`] installs handlers that record both instead, and
//! [`GpuContext::check`] turns a recorded failure into a [`Error`], so a
//! GPU fault ends a run with an error naming the adapter, never a panic.
//!
//! Machines without a GPU run on lavapipe, Mesa's Vulkan driver on the CPU
//! (`apt-get install mesa-vulkan-drivers`); [`GpuContext::adapter_kind`]
//! says which kind was found, so callers can prefer a CPU backend there.

use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// What the found adapter is, from the driver's own report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdapterKind {
    /// A software rasteriser on the CPU (lavapipe, llvmpipe, SwiftShader).
    Cpu,
    /// A GPU sharing memory with the CPU.
    IntegratedGpu,
    /// A GPU with its own memory.
    DiscreteGpu,
    /// A GPU behind a hypervisor.
    VirtualGpu,
    /// The driver did not say.
    Other,
}

impl AdapterKind {
    /// Whether the "GPU" is really the CPU, where a CPU backend may win.
    pub fn is_cpu(self) -> bool {
        self == AdapterKind::Cpu
    }

    fn from_device_type(device_type: wgpu::DeviceType) -> Self {
        match device_type {
            wgpu::DeviceType::Cpu => AdapterKind::Cpu,
            wgpu::DeviceType::IntegratedGpu => AdapterKind::IntegratedGpu,
            wgpu::DeviceType::DiscreteGpu => AdapterKind::DiscreteGpu,
            wgpu::DeviceType::VirtualGpu => AdapterKind::VirtualGpu,
            wgpu::DeviceType::Other => AdapterKind::Other,
        }
    }
}

/// How [`GpuContext::with_options`] opens a device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpuOptions {
    /// Backends to look for adapters on; nadir's wgpu is built with
    /// Vulkan only.
    pub backends: wgpu::Backends,
    /// On a CPU adapter, let the buffers kernels read be mapped
    /// (`MAPPABLE_PRIMARY_BUFFERS`), so uploads write them directly.
    pub mapped_uploads: bool,
}

impl Default for GpuOptions {
    fn default() -> Self {
        Self { backends: wgpu::Backends::VULKAN, mapped_uploads: true }
    }
}

/// Failures the device handlers recorded, first one kept.
#[derive(Debug, Default)]
struct DeviceHealth {
    lost: Mutex<Option<String>>,
    error: Mutex<Option<String>>,
}

/// An adapter with its device and queue, and the recorded device health.
#[derive(Debug, Clone)]
pub struct GpuContext {
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    health: Arc<DeviceHealth>,
    adapter_name: String,
}

/// An adapter as the log names it: "llvmpipe (...) (Vulkan, Cpu)".
fn adapter_name(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// The best adapter of `backends`, preferring a real GPU over lavapipe.
fn best_adapter(backends: wgpu::Backends) -> Result<wgpu::Adapter> {
    let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
    descriptor.backends = backends;
    let instance = wgpu::Instance::new(descriptor);
    let adapter_options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    };
    pollster::block_on(instance.request_adapter(&adapter_options)).map_err(|error| {
        let names: Vec<&str> = backends.iter_names().map(|(name, _)| name).collect();
        Error::NoAdapter { backends: names.join(" | "), reason: error.to_string() }
    })
}

impl GpuContext {
    /// Opens a device on the best Vulkan adapter (the one backend nadir is
    /// built with), preferring a real GPU over lavapipe.
    pub fn new() -> Result<Self> {
        Self::with_options(GpuOptions::default())
    }

    /// Opens a device on the best adapter only if it is a real GPU (for
    /// `--backend auto`); on a CPU adapter (lavapipe) no device is opened,
    /// everything made is released and `Err(name)` names the adapter.
    pub fn new_unless_cpu_adapter() -> Result<Result<Self, String>> {
        let options = GpuOptions::default();
        let adapter = best_adapter(options.backends)?;
        let info = adapter.get_info();
        if AdapterKind::from_device_type(info.device_type).is_cpu() {
            return Ok(Err(adapter_name(&info)));
        }
        Self::on_adapter(adapter, options.mapped_uploads).map(Ok)
    }

    /// Opens a device as `options` say.
    pub fn with_options(options: GpuOptions) -> Result<Self> {
        Self::on_adapter(best_adapter(options.backends)?, options.mapped_uploads)
    }

    fn on_adapter(adapter: wgpu::Adapter, mapped_uploads: bool) -> Result<Self> {
        let info = adapter.get_info();
        let adapter_name = adapter_name(&info);
        let mut required_features = wgpu::Features::empty();
        let mappable = wgpu::Features::MAPPABLE_PRIMARY_BUFFERS;
        // On a CPU adapter device memory is host memory: mapping buffers
        // the kernels read lets uploads be one copy instead of two.
        let cpu = info.device_type == wgpu::DeviceType::Cpu;
        if mapped_uploads && cpu && adapter.features().contains(mappable) {
            required_features |= mappable;
        }
        let descriptor = wgpu::DeviceDescriptor {
            label: Some("nadir device"),
            required_features,
            // The adapter's own limits: lavapipe and desktop GPUs allow far
            // larger storage buffers than WebGPU's defaults.
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&descriptor)).map_err(|error| {
                Error::RequestDevice { adapter: adapter_name.clone(), reason: error.to_string() }
            })?;
        let health = Arc::new(DeviceHealth::default());
        let lost = Arc::clone(&health);
        device.set_device_lost_callback(move |reason, message| {
            // `Destroyed` also comes when the last handle drops, when no one
            // is left to read it; recording it is harmless then.
            let mut slot = lost.lost.lock().unwrap_or_else(|e| e.into_inner());
            slot.get_or_insert_with(|| format!("{reason:?}: {message}"));
        });
        let errors = Arc::clone(&health);
        device.on_uncaptured_error(Arc::new(move |error: wgpu::Error| {
            tracing::error!("wgpu: {error}");
            let mut slot = errors.error.lock().unwrap_or_else(|e| e.into_inner());
            slot.get_or_insert_with(|| error.to_string());
        }));
        Ok(Self { info, device, queue, health, adapter_name })
    }

    /// Wraps a host application's own device and queue (and its adapter's
    /// info, for messages), so that nadir's GPU stages share them instead
    /// of opening a device of their own.
    ///
    /// The host keeps its handlers: nadir installs no error or device-lost
    /// callback on a host's device, so failures that wgpu cannot return
    /// from a call go to the host's handlers, and nadir reports what its own
    /// calls return (failed polls and maps).
    pub fn from_host(info: wgpu::AdapterInfo, device: wgpu::Device, queue: wgpu::Queue) -> Self {
        let adapter_name = adapter_name(&info);
        Self { info, device, queue, health: Arc::default(), adapter_name }
    }

    /// The adapter's own report: name, backend, device type.
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The device's queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// Adapter name, backend and type, for messages.
    pub fn adapter_name(&self) -> &str {
        &self.adapter_name
    }

    /// Whether the adapter is a real GPU or the CPU (lavapipe).
    pub fn adapter_kind(&self) -> AdapterKind {
        AdapterKind::from_device_type(self.info.device_type)
    }

    /// The features the device was opened with.
    pub fn features(&self) -> wgpu::Features {
        self.device.features()
    }

    /// The device's limits.
    pub fn limits(&self) -> wgpu::Limits {
        self.device.limits()
    }

    /// The first failure the device handlers recorded since creation, if
    /// any: a lost device or an error wgpu could not return.
    pub fn check(&self) -> Result<()> {
        let lost = || self.health.lost.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let adapter = self.adapter_name.clone();
        if let Some(reason) = lost() {
            return Err(Error::DeviceLost { adapter, reason });
        }
        let error = self.health.error.lock().unwrap_or_else(|e| e.into_inner()).clone();
        if let Some(message) = error {
            // Errors usually follow from a loss that wgpu reports only on
            // its next poll (a destroyed device): report the cause.
            let _ = self.device.poll(wgpu::PollType::Poll);
            if let Some(reason) = lost() {
                return Err(Error::DeviceLost { adapter, reason });
            }
            return Err(Error::Device { adapter, message });
        }
        Ok(())
    }

    /// Waits for `submission` (or everything submitted) to finish and runs
    /// the map callbacks that became ready.
    pub fn wait(&self, submission: Option<wgpu::SubmissionIndex>) -> Result<()> {
        let poll = wgpu::PollType::Wait { submission_index: submission, timeout: None };
        self.device.poll(poll).map_err(|error| Error::Poll {
            adapter: self.adapter_name.clone(),
            reason: error.to_string(),
        })?;
        self.check()
    }

    /// Runs the map callbacks that are ready, without blocking.
    pub fn poll(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::Poll).map_err(|error| Error::Poll {
            adapter: self.adapter_name.clone(),
            reason: error.to_string(),
        })?;
        self.check()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_backend_without_adapters_says_how_to_install_lavapipe() {
        // nadir builds wgpu with Vulkan only: asking for Metal finds nothing.
        let options = GpuOptions { backends: wgpu::Backends::METAL, ..GpuOptions::default() };
        let error = GpuContext::with_options(options).unwrap_err();
        let message = error.to_string();
        assert!(matches!(error, Error::NoAdapter { .. }), "{message}");
        assert!(message.contains("METAL"), "{message}");
        assert!(message.contains("apt-get install mesa-vulkan-drivers"), "{message}");
    }

    #[test]
    fn adapter_kinds_follow_the_driver_report() {
        assert!(AdapterKind::from_device_type(wgpu::DeviceType::Cpu).is_cpu());
        assert!(!AdapterKind::from_device_type(wgpu::DeviceType::DiscreteGpu).is_cpu());
        assert_eq!(
            AdapterKind::from_device_type(wgpu::DeviceType::IntegratedGpu),
            AdapterKind::IntegratedGpu
        );
    }

    #[test]
    fn the_installed_adapter_opens_and_reports_its_kind() {
        let context = match GpuContext::new() {
            Ok(context) => context,
            Err(error) => {
                panic!("GPU tests need an adapter (make test installs lavapipe): {error}")
            }
        };
        let limits = context.limits();
        eprintln!(
            "{}: kind {:?}, features {:?}, max storage binding {} B, max uniform binding {} B",
            context.adapter_name(),
            context.adapter_kind(),
            context.features(),
            limits.max_storage_buffer_binding_size,
            limits.max_uniform_buffer_binding_size
        );
        assert!(context.check().is_ok());
        context.wait(None).unwrap();
    }
}
