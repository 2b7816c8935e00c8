//! The live bridge: a ROS 2 node (DDS, through `ros2-client`) that hears the tracker's topic,
//! sends each message as a frame on one `Track` stream, and publishes the answer. A bounded
//! queue sits between the two (a full one drops the newest message and counts it: a slow
//! server must not grow memory); a broken stream is opened again after `reconnect_s` and its
//! tracks re-warmed from their recent poses.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use futures::StreamExt;
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile,
    dds::rustdds,
    qos::{History, WhenFull},
};
use serde::Serialize;
use serde::de::DeserializeOwned;
use tokio::sync::mpsc;

use crate::answer::{Outputs, outputs};
use crate::config::{BridgeConfig, InputType, Reliability};
use crate::msg::RosType;
use crate::msg::input::{People, TrackedPersons};
use crate::msg::output::{MarkerArray, PointCloud2, PredictedObjects, PredictedPoses};
use crate::session::{InputFrame, Session, prediction_options};
use crate::{Error, Result};

/// Tracker messages waiting for the server, at most.
const QUEUE: usize = 64;

/// What the bridge has done, for its log line at exit and for tests.
#[derive(Debug, Default)]
pub struct Counters {
    pub received: AtomicU64,
    pub dropped: AtomicU64,
    pub answered: AtomicU64,
    pub failed: AtomicU64,
    pub reconnects: AtomicU64,
}

fn dds(e: impl std::fmt::Debug) -> Error {
    Error::Dds(format!("{e:?}"))
}

fn topic_name(t: &str) -> Result<Name> {
    let (ns, base) = crate::names::topic(t).map_err(Error::Config)?;
    Name::new(&ns, &base).map_err(dds)
}

/// The DDS topic of ROS topic `topic` carrying `M` (the names mangled as ROS 2 does).
fn ros_topic<M: RosType>(node: &mut Node, topic: &str, qos: &QosProfile) -> Result<rustdds::Topic> {
    node.create_topic(
        &topic_name(topic)?,
        MessageTypeName::new(M::PACKAGE, M::NAME),
        qos,
    )
    .map_err(dds)
}

fn publisher<M: RosType + Serialize>(node: &mut Node, topic: &str) -> Result<Publisher<M>> {
    let qos = QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 10 });
    let t = ros_topic::<M>(node, topic, &qos)?;
    node.create_publisher::<M>(&t, Some(qos)).map_err(dds)
}

/// Runs the bridge until `shutdown` resolves.
pub async fn run(
    cfg: BridgeConfig,
    counters: Arc<Counters>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let ctx = Context::with_options(ContextOptions::new().domain_id(cfg.domain_id)).map_err(dds)?;
    let mut node = ctx
        .new_node(
            NodeName::new("/", &format!("tpose_bridge_{}", cfg.robot)).map_err(dds)?,
            NodeOptions::new(),
        )
        .map_err(dds)?;
    let spinner = node.spinner().map_err(dds)?;
    // The spinner answers ROS discovery; it runs on an executor of its own.
    std::thread::Builder::new()
        .name("ros2-spinner".into())
        .spawn(move || futures::executor::block_on(spinner.spin()))
        .map_err(|e| Error::Dds(e.to_string()))?;

    let objects = publisher::<PredictedObjects>(&mut node, &cfg.objects_topic)?;
    let poses = publisher::<PredictedPoses>(&mut node, &cfg.poses_topic)?;
    let markers = publisher::<MarkerArray>(&mut node, &cfg.markers_topic)?;
    let cloud = match cfg.cloud_topic.as_str() {
        "" => None,
        t => Some(publisher::<PointCloud2>(&mut node, t)?),
    };

    let in_qos = match cfg.input_reliability {
        Reliability::BestEffort => QosProfile::subscription_default().reliability_best_effort(),
        Reliability::Reliable => {
            QosProfile::subscription_default().reliability_reliable(WhenFull::DEFAULT)
        }
    }
    .history(History::KeepLast { depth: 10 });
    let (tx, rx) = mpsc::channel::<InputFrame>(QUEUE);
    let skip = cfg.skip_occluded;
    let reader = async {
        match cfg.input_type {
            InputType::TrackedPersons => {
                listen::<TrackedPersons>(&mut node, &cfg.input_topic, in_qos, &tx, &counters, |m| {
                    InputFrame::from_tracked_persons(m, skip)
                })
                .await
            }
            InputType::People => {
                listen::<People>(&mut node, &cfg.input_topic, in_qos, &tx, &counters, |m| {
                    InputFrame::from_people(m)
                })
                .await
            }
        }
    };
    let worker = answer_frames(&cfg, rx, &counters, |o: Outputs| async {
        let _ = objects.async_publish(o.objects).await;
        for p in o.poses {
            let _ = poses.async_publish(p).await;
        }
        let _ = markers.async_publish(o.markers).await;
        if let (Some(p), Some(c)) = (&cloud, o.cloud) {
            let _ = p.async_publish(c).await;
        }
    });
    tokio::select! {
        r = reader => r,
        r = worker => r,
        () = shutdown => Ok(()),
    }
}

async fn listen<M: RosType + DeserializeOwned + 'static>(
    node: &mut Node,
    topic: &str,
    qos: QosProfile,
    tx: &mpsc::Sender<InputFrame>,
    counters: &Counters,
    to_frame: impl Fn(&M) -> InputFrame,
) -> Result<()> {
    let t = ros_topic::<M>(node, topic, &qos)?;
    let sub = node.create_subscription::<M>(&t, Some(qos)).map_err(dds)?;
    tracing::info!(topic, r#type = M::ros_name(), "listening");
    let mut stream = std::pin::pin!(sub.async_stream());
    while let Some(m) = stream.next().await {
        match m {
            Ok((m, _)) => {
                counters.received.fetch_add(1, Ordering::Relaxed);
                if tx.try_send(to_frame(&m)).is_err() {
                    counters.dropped.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("the server is behind: a tracker message was dropped");
                }
            }
            Err(e) => tracing::warn!(error = ?e, "a tracker message could not be read"),
        }
    }
    Ok(())
}

/// Sends each frame, waits for its answer and hands the outputs to `publish`; reconnects.
pub async fn answer_frames<F, Fut>(
    cfg: &BridgeConfig,
    mut rx: mpsc::Receiver<InputFrame>,
    counters: &Counters,
    publish: F,
) -> Result<()>
where
    F: Fn(Outputs) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let options = prediction_options(&cfg.options, cfg.samples_as_paths);
    let mut session = Session::new();
    let mut tracker = tpose_client::Tracker::new(cfg.client()?, options.clone(), cfg.rewarm_poses);
    while let Some(frame) = rx.recv().await {
        match tracker.send(session.request(&frame, &options)).await {
            Ok(answer) => {
                let answer = answer.response;
                counters.answered.fetch_add(1, Ordering::Relaxed);
                if let Some(e) = &answer.frame_error {
                    tracing::warn!(code = e.code, message = %e.message, "the server refused a frame");
                }
                publish(outputs(&frame, &answer, cfg.outputs(), &session)).await;
            }
            Err(e @ tpose_client::Error::Connect { .. }) => {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(error = %e, "the server cannot be reached; the frame is dropped");
                tokio::time::sleep(std::time::Duration::from_secs_f64(cfg.reconnect_s)).await;
            }
            Err(e) => {
                counters.failed.fetch_add(1, Ordering::Relaxed);
                counters.reconnects.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(error = %e, "the stream broke; its tracks re-warm on the next one");
            }
        }
    }
    Ok(())
}
