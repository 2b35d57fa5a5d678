//! Training (docs/DESIGN.md, Network): datasets from `genmapping sim`, Bidirectional Data
//! Augmentation, the three losses, AdamW with cosine annealing, per-epoch validation mIoU,
//! atomic checkpoints that can be resumed, and a CSV log.

pub mod data;
pub mod loss;
pub mod photometric;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::classes::NUM_CLASSES;
use crate::eval::metrics::{IouAccumulator, IouReport, score_cell};
use crate::model::NetworkConfig;
use crate::model::infer::{load_weights_file, save_weights, to_network_input};
use crate::model::network::GenMapping;
use data::{AugmentPolicy, FrameRef, Loader, Sample, Source};
use loss::{LossWeights, Targets, losses};

/// What can stop a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A dataset or frame that cannot be used.
    #[error("dataset {}: {reason}", path.display())]
    Data {
        /// The dataset folder.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Options that make no sense.
    #[error("training options: {0}")]
    Options(String),
    /// The network refused its inputs or its weights.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// A checkpoint, log or optimizer state that cannot be written or read.
    #[error("{}: {reason}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The loss became NaN or infinite.
    #[error("the loss diverged at step {step} ({value})")]
    Diverged {
        /// Global step.
        step: usize,
        /// The value seen.
        value: f32,
    },
}

/// How to train.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Dataset folders (`genmapping sim` output), all of one rig.
    pub data: Vec<PathBuf>,
    /// Datasets to validate on; empty: every 10th training frame is held out (all frames
    /// when there are too few).
    pub val_data: Vec<PathBuf>,
    /// Network configuration (`lite`, `paper` or a YAML path).
    pub config: String,
    /// Epochs to reach (a resumed run continues up to this count).
    pub epochs: usize,
    /// Samples per step.
    pub batch: usize,
    /// Weights written every epoch (and beside it `.optim.bpk`, `.state.json`, `.csv`).
    pub out: PathBuf,
    /// A checkpoint written by an earlier run to continue from.
    pub resume: Option<PathBuf>,
    /// Train without the OSM prior (the raster is all zeros).
    pub no_osm: bool,
    /// BiDA's forward augmentation on.
    pub augment: bool,
    /// Photometric augmentation of the camera images on ([`photometric`]).
    pub photometric: bool,
    /// Probability of training a sample with an empty OSM prior.
    pub osm_dropout: f64,
    /// Weights to start from instead of a random initialisation (fine-tuning); unlike
    /// `resume`, a fresh schedule, optimizer and log.
    pub init: Option<PathBuf>,
    /// Initial learning rate (paper: 2.5e-4).
    pub lr: f64,
    /// Final learning rate of the cosine schedule (paper: 1e-5).
    pub min_lr: f64,
    /// AdamW weight decay.
    pub weight_decay: f32,
    /// Loss weights.
    pub loss: LossWeights,
    /// Seed of the shuffles, the augmentation and the initial weights.
    pub seed: u64,
    /// Data-loader threads.
    pub loader_threads: usize,
    /// Stop after this many steps per epoch (`None`: the whole training split).
    pub steps_per_epoch: Option<usize>,
    /// Stop after this epoch, with the learning-rate schedule still spanning `epochs` (a
    /// later `resume` can go on); `None`: run to `epochs`.
    pub stop_after: Option<usize>,
}

impl TrainOptions {
    /// The paper's settings for `data`, writing `out`.
    pub fn new(data: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            data,
            val_data: Vec::new(),
            config: "lite".into(),
            epochs: 1,
            batch: 1,
            out,
            resume: None,
            no_osm: false,
            augment: true,
            photometric: false,
            osm_dropout: 0.0,
            init: None,
            lr: 2.5e-4,
            min_lr: 1e-5,
            weight_decay: 1e-4,
            loss: LossWeights::default(),
            seed: 0,
            loader_threads: 1,
            steps_per_epoch: None,
            stop_after: None,
        }
    }
}

/// One optimizer step, as reported to the caller (progress bars, logs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Global step, from 1.
    pub step: usize,
    /// Steps in the whole run.
    pub total_steps: usize,
    /// Total loss of this step.
    pub loss: f32,
    /// CE of the BEV head.
    pub loss_bev: f32,
    /// CE of the perspective head.
    pub loss_pv: f32,
    /// CVML term.
    pub loss_cvml: f32,
    /// Learning rate used.
    pub lr: f64,
}

/// One epoch's row of the CSV log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRow {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Mean total loss over the epoch's steps (the CSV's first "loss" column).
    pub loss: f64,
    /// Mean BEV cross-entropy.
    pub loss_bev: f64,
    /// Mean perspective cross-entropy.
    pub loss_pv: f64,
    /// Mean CVML term.
    pub loss_cvml: f64,
    /// Learning rate at the epoch's last step.
    pub lr: f64,
    /// Validation mIoU.
    pub val_miou: f64,
    /// Validation IoU of divider, ped_crossing, boundary (`NaN`: not labelled, or absent from
    /// both truth and prediction; `null` in the state file).
    #[serde(with = "nan_as_null")]
    pub val_iou: [f64; 3],
    /// Wall seconds of the epoch (training and validation).
    pub seconds: f64,
}

/// IoUs with `NaN` (no score) as JSON `null`, which serde_json writes for `NaN` but cannot
/// read back into an `f64`: a state file must resume.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 3], s: S) -> Result<S::Ok, S::Error> {
        v.map(|x| (!x.is_nan()).then_some(x)).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        Ok(<[Option<f64>; 3]>::deserialize(d)?.map(|x| x.unwrap_or(f64::NAN)))
    }
}

/// Where a run stands, written beside the weights every epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epoch: usize,
    /// Global steps completed.
    pub step: usize,
    /// Steps of the whole schedule.
    pub total_steps: usize,
    /// Network configuration name.
    pub config: String,
    /// Seed.
    pub seed: u64,
    /// Datasets trained on.
    pub data: Vec<PathBuf>,
    /// Rows logged so far.
    pub log: Vec<EpochRow>,
}

/// What a finished run gives back.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Per epoch, including those of an earlier run this one resumed.
    pub log: Vec<EpochRow>,
    /// Whether validation ran on the training frames (too few frames to hold any out).
    pub validated_on_training_frames: bool,
    /// Frames trained on and validated on.
    pub split: (usize, usize),
}

/// The files a run writes beside `out`.
pub fn sidecar(out: &Path, suffix: &str) -> PathBuf {
    let stem = out.with_extension("");
    PathBuf::from(format!("{}{suffix}", stem.display()))
}

/// Learning rate at `step` (0-based) of a cosine schedule from `lr` to `min_lr` over `total`.
pub fn cosine_lr(lr: f64, min_lr: f64, step: usize, total: usize) -> f64 {
    let t = step as f64 / total.max(1) as f64;
    min_lr + 0.5 * (lr - min_lr) * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
}

fn io_err(path: &Path) -> impl Fn(String) -> TrainError + '_ {
    move |reason| TrainError::Io {
        path: path.to_path_buf(),
        reason,
    }
}

/// Trains a network; `on_step` hears of every step (for a progress bar), `on_epoch` of every
/// finished epoch.
pub fn train(
    opts: &TrainOptions,
    mut on_step: impl FnMut(&StepInfo),
    mut on_epoch: impl FnMut(&EpochRow),
) -> Result<TrainReport, TrainError> {
    check_options(opts)?;
    let cfg = NetworkConfig::named(&opts.config)?;
    let split = Split::open(opts)?;
    let steps_per_epoch = {
        let full = split.train_frames.len().div_ceil(opts.batch);
        opts.steps_per_epoch.map_or(full, |s| s.min(full).max(1))
    };
    let total_steps = steps_per_epoch * opts.epochs;
    let run = Run {
        opts,
        cfg,
        split,
        steps_per_epoch,
        total_steps,
        device: Device::default().autodiff(),
        plain: Device::default(),
    };
    let (mut net, mut optim, mut state) = run.start()?;

    let csv_path = sidecar(&opts.out, ".csv");
    let last_epoch = opts.stop_after.map_or(opts.epochs, |e| e.min(opts.epochs));
    for epoch in state.epoch + 1..=last_epoch {
        let t0 = Instant::now();
        let (trained, sums) = run.train_epoch(epoch, net, &mut optim, &mut state, &mut on_step)?;
        net = trained;
        let report = validate(
            &run.cfg,
            &net.valid(),
            &run.split.val_sources,
            &run.split.val_refs,
            &run.plain,
        )?;
        let row = sums.row(epoch, &report, t0.elapsed().as_secs_f64());
        state.epoch = epoch;
        state.log.push(row.clone());
        write_checkpoint(&net, &optim, &state, &opts.out)?;
        write_csv(&state.log, &csv_path)?;
        on_epoch(&row);
    }
    Ok(TrainReport {
        log: state.log,
        validated_on_training_frames: run.split.on_train,
        split: (run.split.train_frames.len(), run.split.val_refs.len()),
    })
}

/// Refuses options that cannot make a run, before any dataset is opened.
fn check_options(opts: &TrainOptions) -> Result<(), TrainError> {
    if opts.data.is_empty() {
        return Err(TrainError::Options("no --data given".into()));
    }
    if opts.batch == 0 || opts.epochs == 0 {
        return Err(TrainError::Options("batch and epochs must be ≥ 1".into()));
    }
    // `--out w.csv` would have the log overwrite the weights. Only the log can collide: a
    // sidecar replaces the last extension, and the others' suffixes have two.
    if sidecar(&opts.out, ".csv") == opts.out {
        return Err(TrainError::Options(format!(
            "--out {} is where the run writes its .csv file; name the weights W.bpk",
            opts.out.display()
        )));
    }
    Ok(())
}

/// The opened datasets and which of their frames train and which validate.
struct Split {
    /// Training sources.
    sources: Arc<Vec<Source>>,
    /// Validation sources (the training ones when no `val_data` is given).
    val_sources: Arc<Vec<Source>>,
    /// Frames trained on.
    train_frames: Vec<FrameRef>,
    /// Frames validated on, in `val_sources`.
    val_refs: Vec<FrameRef>,
    /// Whether validation runs on the training frames.
    on_train: bool,
}

impl Split {
    /// Opens the training and validation datasets and splits their frames.
    fn open(opts: &TrainOptions) -> Result<Self, TrainError> {
        let sources: Vec<Source> = opts
            .data
            .iter()
            .map(|d| Source::open(d, opts.no_osm))
            .collect::<Result<_, _>>()?;
        let val_sources: Vec<Source> = opts
            .val_data
            .iter()
            .map(|d| Source::open(d, opts.no_osm))
            .collect::<Result<_, _>>()?;
        check_same_rig(&sources)?;
        let all = frames_of(&sources);
        if all.is_empty() {
            return Err(TrainError::Options("the datasets hold no frames".into()));
        }
        let (train_frames, val_frames, on_train) = if !val_sources.is_empty() {
            (all.clone(), Vec::new(), false)
        } else if all.len() <= 4 {
            tracing::warn!(
                frames = all.len(),
                "too few frames to hold any out: validation uses the training frames"
            );
            (all.clone(), all.clone(), true)
        } else {
            let (val, train): (Vec<_>, Vec<_>) = all.iter().partition(|f| f.frame % 10 == 9);
            let val = if val.is_empty() { vec![all[0]] } else { val };
            (train, val, false)
        };
        let val_refs: Vec<FrameRef> = if val_sources.is_empty() {
            val_frames
        } else {
            frames_of(&val_sources)
        };
        let sources = Arc::new(sources);
        let val_sources = if val_sources.is_empty() {
            sources.clone()
        } else {
            Arc::new(val_sources)
        };
        Ok(Self {
            sources,
            val_sources,
            train_frames,
            val_refs,
            on_train,
        })
    }
}

/// What every epoch of a run shares.
struct Run<'a> {
    /// The caller's options.
    opts: &'a TrainOptions,
    /// Network configuration.
    cfg: NetworkConfig,
    /// Datasets and frames.
    split: Split,
    /// Optimizer steps per epoch.
    steps_per_epoch: usize,
    /// Steps of the whole schedule.
    total_steps: usize,
    /// Device that records gradients.
    device: Device,
    /// Device for validation.
    plain: Device,
}

/// Loss sums of an epoch's steps, and the learning rate of its last one.
struct EpochSums {
    /// Sums of total, BEV, perspective and CVML loss.
    sums: [f64; 4],
    /// Steps taken.
    steps: usize,
    /// Learning rate at the last step.
    lr: f64,
}

impl EpochSums {
    /// The epoch's log row: mean losses and the validation scores.
    fn row(&self, epoch: usize, report: &IouReport, seconds: f64) -> EpochRow {
        let mean = |s: f64| s / self.steps.max(1) as f64;
        EpochRow {
            epoch,
            loss: mean(self.sums[0]),
            loss_bev: mean(self.sums[1]),
            loss_pv: mean(self.sums[2]),
            loss_cvml: mean(self.sums[3]),
            lr: self.lr,
            val_miou: report.miou,
            val_iou: report.iou,
            seconds,
        }
    }
}

impl Run<'_> {
    /// The network, optimizer and state to start from: fresh, from `init` or resumed.
    fn start(&self) -> Result<(GenMapping, ModuleOptimizer, TrainState), TrainError> {
        let opts = self.opts;
        // Seeding first makes the initial weights (and dropout) a function of `--seed`, so a
        // run can be repeated.
        self.device.seed(opts.seed);
        let mut net = self.cfg.init(&self.device);
        let optim = AdamWConfig::new()
            .with_weight_decay(opts.weight_decay)
            .init();
        let state = TrainState {
            epoch: 0,
            step: 0,
            total_steps: self.total_steps,
            config: opts.config.clone(),
            seed: opts.seed,
            data: opts.data.clone(),
            log: Vec::new(),
        };
        if let Some(init) = &opts.init {
            if opts.resume.is_some() {
                return Err(TrainError::Options(
                    "--init and --resume exclude each other (a resumed run has its weights)".into(),
                ));
            }
            net = match load_weights_file(net.clone(), init) {
                Ok(loaded) => loaded,
                Err(e) if net.drivable.is_some() => {
                    // Weights of the same network without the drivable head (a stage 1 trained
                    // before it): every other layer starts from them, the head fresh.
                    let head = net.drivable.take();
                    let mut loaded = load_weights_file(net, init).map_err(|_| e)?;
                    loaded.drivable = head;
                    tracing::info!("{} has no drivable head; it starts fresh", init.display());
                    loaded
                }
                Err(e) => return Err(e.into()),
            };
            tracing::info!("starting from the weights in {}", init.display());
        }
        match &opts.resume {
            Some(ckpt) => self.resume(ckpt, net, optim),
            None => Ok((net, optim, state)),
        }
    }

    /// Loads the weights, optimizer and state of checkpoint `ckpt`.
    fn resume(
        &self,
        ckpt: &Path,
        net: GenMapping,
        optim: ModuleOptimizer,
    ) -> Result<(GenMapping, ModuleOptimizer, TrainState), TrainError> {
        let state_path = sidecar(ckpt, ".state.json");
        let text =
            std::fs::read_to_string(&state_path).map_err(|e| io_err(&state_path)(e.to_string()))?;
        let prev: TrainState =
            serde_json::from_str(&text).map_err(|e| io_err(&state_path)(e.to_string()))?;
        if prev.config != self.opts.config {
            return Err(TrainError::Options(format!(
                "checkpoint {} is of config {}, not {}",
                ckpt.display(),
                prev.config,
                self.opts.config
            )));
        }
        let net = load_weights_file(net, ckpt)?;
        let optim_path = sidecar(ckpt, ".optim.bpk");
        let optim = optim
            .load(&optim_path)
            .map_err(|e| io_err(&optim_path)(format!("{e:?}")))?;
        let state = TrainState {
            total_steps: self.total_steps,
            ..prev
        };
        tracing::info!(
            epoch = state.epoch,
            step = state.step,
            "resumed from {}",
            ckpt.display()
        );
        Ok((net, optim, state))
    }

    /// Trains one epoch over a fresh shuffle of the training frames.
    fn train_epoch(
        &self,
        epoch: usize,
        mut net: GenMapping,
        optim: &mut ModuleOptimizer,
        state: &mut TrainState,
        on_step: &mut impl FnMut(&StepInfo),
    ) -> Result<(GenMapping, EpochSums), TrainError> {
        let opts = self.opts;
        let mut order = self.split.train_frames.clone();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            opts.seed ^ (epoch as u64) << 32,
        ));
        order.truncate(self.steps_per_epoch * opts.batch);
        let loader = Loader::start(
            self.cfg.clone(),
            self.split.sources.clone(),
            order,
            AugmentPolicy {
                bida: opts.augment,
                photometric: opts.photometric,
                osm_dropout: opts.osm_dropout,
            },
            opts.seed.wrapping_add(epoch as u64 * 7919),
            opts.loader_threads,
        );
        let mut sums = EpochSums {
            sums: [0.0; 4],
            steps: 0,
            lr: opts.lr,
        };
        'steps: for _ in 0..self.steps_per_epoch {
            let mut batch = Vec::with_capacity(opts.batch);
            for _ in 0..opts.batch {
                match loader.next_sample() {
                    Some(s) => batch.push(s?),
                    None => break,
                }
            }
            if batch.is_empty() {
                break 'steps;
            }
            let lr = cosine_lr(opts.lr, opts.min_lr, state.step, self.total_steps);
            sums.lr = lr;
            let parts;
            state.step += 1;
            (net, parts) =
                train_step(net, optim, &batch, lr, &opts.loss, &self.device, state.step)?;
            sums.steps += 1;
            for (s, p) in sums.sums.iter_mut().zip(parts) {
                *s += f64::from(p);
            }
            on_step(&StepInfo {
                epoch,
                step: state.step,
                total_steps: self.total_steps,
                loss: parts[0],
                loss_bev: parts[1],
                loss_pv: parts[2],
                loss_cvml: parts[3],
                lr,
            });
        }
        drop(loader);
        Ok((net, sums))
    }
}

/// One optimisation step on `batch`: forward, the three losses, backward, AdamW at `lr`.
/// Returns the updated network and the loss terms (total, BEV, perspective, CVML); a
/// non-finite total is [`TrainError::Diverged`] at `step`, the global step number.
pub fn train_step(
    net: GenMapping,
    optim: &mut ModuleOptimizer,
    batch: &[Sample],
    lr: f64,
    weights: &LossWeights,
    device: &Device,
    step: usize,
) -> Result<(GenMapping, [f32; 4]), TrainError> {
    let refs: Vec<_> = batch.iter().collect();
    let inputs: Vec<_> = batch.iter().map(|s| &s.inputs).collect();
    let out = net.forward(to_network_input(&inputs, device))?;
    let targets = Targets::new(&refs, weights, device);
    let l = losses(&out, &targets, weights);
    let parts = [
        scalar(&l.total)?,
        scalar(&l.bev)?,
        scalar(&l.pv)?,
        scalar(&l.cvml)?,
    ];
    if !parts[0].is_finite() {
        return Err(TrainError::Diverged {
            step,
            value: parts[0],
        });
    }
    let grads = GradientsParams::from_grads(l.total.backward(), &net);
    Ok((optim.step(lr, net, grads), parts))
}

fn scalar(t: &Tensor<1>) -> Result<f32, TrainError> {
    t.clone()
        .into_data()
        .try_into_vec::<f32>()
        .ok()
        .and_then(|v| v.first().copied())
        .ok_or_else(|| TrainError::Options("a loss tensor could not be read back".into()))
}

/// Every frame of every source, in order.
fn frames_of(sources: &[Source]) -> Vec<FrameRef> {
    sources
        .iter()
        .enumerate()
        .flat_map(|(s, src)| {
            (0..src.dataset.len()).map(move |f| FrameRef {
                source: s,
                frame: f,
            })
        })
        .collect()
}

fn check_same_rig(sources: &[Source]) -> Result<(), TrainError> {
    let first = sources[0].dataset.rig();
    for s in &sources[1..] {
        let rig = s.dataset.rig();
        let same =
            rig.cameras.len() == first.cameras.len()
                && rig.cameras.iter().zip(&first.cameras).all(|(a, b)| {
                    a.model.width == b.model.width && a.model.height == b.model.height
                });
        if !same {
            return Err(TrainError::Data {
                path: s.dir.clone(),
                reason: format!(
                    "its rig differs in cameras or image sizes from {}; train on one rig at a time",
                    sources[0].dir.display()
                ),
            });
        }
    }
    Ok(())
}

/// mIoU of `net` over `frames` (no augmentation), HDMapNet convention.
pub fn validate(
    cfg: &NetworkConfig,
    net: &GenMapping,
    sources: &Arc<Vec<Source>>,
    frames: &[FrameRef],
    device: &Device,
) -> Result<IouReport, TrainError> {
    // A class counts only where the frame's dataset labels it; one no dataset labels is n/a.
    let mut acc = IouAccumulator::new();
    let loader = Loader::start(
        cfg.clone(),
        sources.clone(),
        frames.to_vec(),
        AugmentPolicy::NONE,
        0,
        1,
    );
    while let Some(sample) = loader.next_sample() {
        let sample = sample?;
        let logits = net.forward_bev(to_network_input(&[&sample.inputs], device))?;
        let mut pred = argmax_classes(logits)?;
        // Scored as the pipeline maps: a cell no camera sees is background.
        for (p, &c) in pred.iter_mut().zip(&sample.inputs.count) {
            if c == 0 {
                *p = 0;
            }
        }
        acc.add_labelled(&pred, &sample.gt, sample.labelled);
    }
    Ok(acc.report())
}

/// Per-cell argmax of [1, 4, rows, cols] logits.
pub fn argmax_classes(logits: Tensor<4>) -> Result<Vec<u8>, TrainError> {
    let [_, c, rows, cols] = logits.dims();
    debug_assert_eq!(c, NUM_CLASSES);
    let v: Vec<f32> = logits
        .into_data()
        .try_into_vec()
        .map_err(|e| TrainError::Options(format!("reading logits back: {e:?}")))?;
    Ok(crate::classes::argmax(&v, c, rows * cols))
}

fn write_checkpoint(
    net: &GenMapping,
    optim: &burn::optim::ModuleOptimizer,
    state: &TrainState,
    out: &Path,
) -> Result<(), TrainError> {
    save_weights(&net.valid(), out)?;
    let optim_path = sidecar(out, ".optim.bpk");
    let bytes = optim
        .into_bytes()
        .map_err(|e| io_err(&optim_path)(format!("{e:?}")))?;
    crate::atomic::write_atomic(&optim_path, &bytes)
        .map_err(|e| io_err(&optim_path)(e.to_string()))?;
    let state_path = sidecar(out, ".state.json");
    let text =
        serde_json::to_string_pretty(state).map_err(|e| io_err(&state_path)(e.to_string()))?;
    crate::atomic::write_atomic(&state_path, text.as_bytes())
        .map_err(|e| io_err(&state_path)(e.to_string()))
}

/// Writes the log as CSV (whole file, atomically): one row per epoch.
pub fn write_csv(rows: &[EpochRow], path: &Path) -> Result<(), TrainError> {
    let mut s = String::from(
        "epoch,loss,loss_bev,loss_pv,loss_cvml,lr,val_miou,val_iou_divider,val_iou_ped_crossing,val_iou_boundary,seconds\n",
    );
    for r in rows {
        let [d, p, b] = r.val_iou.map(|v| score_cell(v, 4));
        s.push_str(&format!(
            "{},{:.6},{:.6},{:.6},{:.6},{:.3e},{:.4},{d},{p},{b},{:.1}\n",
            r.epoch, r.loss, r.loss_bev, r.loss_pv, r.loss_cvml, r.lr, r.val_miou, r.seconds
        ));
    }
    crate::atomic::write_atomic(path, s.as_bytes()).map_err(|e| io_err(path)(e.to_string()))
}

/// How much the predicted probabilities move when each input of frame `frame` of `data` is
/// blanked in turn: [IPM image, perspective images, OSM raster], as the largest absolute
/// change of any class probability. A branch whose blanking moves nothing is dead.
pub fn branch_sensitivity(
    model: &crate::model::MapModel,
    data: &Path,
    frame: usize,
) -> Result<[f32; 3], TrainError> {
    let src = Source::open(data, false)?;
    let mut tables = crate::model::input::InputTables::new();
    let sample = data::make_sample(
        model.config(),
        &src,
        frame,
        data::Augment::NONE,
        &mut tables,
    )?;
    let base = model.forward_probs(&sample.inputs)?;
    let mut out = [0.0f32; 3];
    for (k, slot) in out.iter_mut().enumerate() {
        let mut inp = sample.inputs.clone();
        match k {
            0 => inp.ipm.fill(0.0),
            1 => inp.images.fill(0.0),
            _ => inp.osm.fill(0.0),
        }
        let p = model.forward_probs(&inp)?;
        *slot = base
            .iter()
            .zip(&p)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_epoch_row_without_a_score_survives_the_state_file() {
        let row = EpochRow {
            epoch: 1,
            loss: 0.5,
            loss_bev: 0.3,
            loss_pv: 0.1,
            loss_cvml: 0.1,
            lr: 1e-4,
            val_miou: 0.4,
            val_iou: [f64::NAN, 0.25, f64::NAN],
            seconds: 3.0,
        };
        let text = serde_json::to_string(&row).unwrap();
        assert!(text.contains("[null,0.25,null]"), "{text}");
        let back: EpochRow = serde_json::from_str(&text).unwrap();
        assert!(back.val_iou[0].is_nan() && back.val_iou[2].is_nan());
        assert_eq!(back.val_iou[1], 0.25);
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("log.csv");
        write_csv(&[row], &csv).unwrap();
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(
            text.lines().nth(1).unwrap().contains(",n/a,0.2500,n/a,"),
            "{text}"
        );
    }

    #[test]
    fn cosine_schedule_runs_from_lr_to_min() {
        assert!((cosine_lr(2.5e-4, 1e-5, 0, 100) - 2.5e-4).abs() < 1e-12);
        assert!((cosine_lr(2.5e-4, 1e-5, 100, 100) - 1e-5).abs() < 1e-12);
        let mid = cosine_lr(2.5e-4, 1e-5, 50, 100);
        assert!((mid - (2.5e-4 + 1e-5) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn sidecars_sit_beside_the_weights() {
        let p = Path::new("/x/w.bpk");
        assert_eq!(sidecar(p, ".csv"), Path::new("/x/w.csv"));
        assert_eq!(sidecar(p, ".optim.bpk"), Path::new("/x/w.optim.bpk"));
    }
}
