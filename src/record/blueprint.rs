//! The viewer layouts (blueprints) sent with each recording.
//!
//! rerun 0.36's Rust blueprint builder (`rerun::blueprint`, available with just
//! the `sdk` feature) cannot set a view's visible time range, which the run
//! recording needs: trajectories are logged as one short segment per tick
//! (O(ticks) data, instead of re-logging the whole path every tick), and the
//! 3-D view accumulates them with a visible time range from -∞ to the time
//! cursor. So this module writes the same blueprint entities the Python SDK
//! writes (`container/<id>`, `view/<id>`, `view/<id>/ViewContents`,
//! `view/<id>/VisibleTimeRanges`, `viewport`, `time_panel`) into a blueprint
//! store and sends it with an activation command. Ids are derived from names,
//! so the same run gives the same blueprint.
//!
//! View properties go to `view/<id>/<archetype>` as the Python SDK writes
//! them: the 3-D eye (`EyeControls3D`) and grid (`LineGrid3D`), a plot's time
//! axis (`TimeAxis`) and legend (`PlotLegend`). The blueprint and selection
//! panels start collapsed and the time panel simplified, so the views get the
//! window; the time cursor follows the data (at the end of a finished run).

use rerun::blueprint::components::{
    AutoLayout, AutoViews, ColumnShare, ContainerKind, Corner2D, IncludedContent, PanelState,
    PlayState, QueryExpression, RootContainer, RowShare, TimelineName, ViewClass, VisibleTimeRange,
};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, EyeControls3D, LineGrid3D, PanelBlueprint, PlotLegend, TimeAxis,
    TimePanelBlueprint, ViewBlueprint, ViewContents, ViewportBlueprint, VisibleTimeRanges,
};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder, RecordingStreamResult};
use std::sync::Arc;

/// A view property: the archetype logged at `view/<id>/<name>`.
pub(crate) type Property = (&'static str, Arc<dyn AsComponents + Send + Sync>);

/// A node of the layout tree.
#[derive(Clone)]
pub(crate) enum Node {
    /// A view: class (`"3D"`, `"TimeSeries"`, `"TextLog"`), name, origin,
    /// contents queries, and the timelines on which it shows everything from
    /// -∞ up to the cursor (empty: the viewer's default, latest-at).
    View {
        class: &'static str,
        name: String,
        origin: String,
        contents: Vec<String>,
        accumulate_on: Vec<&'static str>,
        /// View properties (eye, axes, ...), by archetype name.
        properties: Vec<Property>,
    },
    /// A container of `kind` with children and optional shares.
    Container {
        kind: ContainerKind,
        name: Option<String>,
        children: Vec<Node>,
        shares: Vec<f32>,
    },
}

impl Node {
    /// A view showing `origin` and everything below it.
    pub(crate) fn view(class: &'static str, name: &str, origin: &str) -> Node {
        Node::View {
            class,
            name: name.to_owned(),
            origin: origin.to_owned(),
            contents: vec!["$origin/**".into()],
            accumulate_on: Vec::new(),
            properties: Vec::new(),
        }
    }

    /// A 3-D view whose eye starts at `position`, looking at `look_target`,
    /// with +Z up (orbiting around the target).
    pub(crate) fn with_eye(self, position: [f32; 3], look_target: [f32; 3]) -> Node {
        let eye = EyeControls3D::new()
            .with_position(position)
            .with_look_target(look_target)
            .with_eye_up([0.0, 0.0, 1.0]);
        self.with_property("EyeControls3D", eye)
    }

    /// A 3-D view whose grid has lines every `spacing` m (every tenth when
    /// zoomed out) at height `z` (just above a ground drawn at z = 0, which
    /// would otherwise hide it), in `rgba`.
    pub(crate) fn with_grid(self, spacing: f32, z: f32, rgba: [u8; 4]) -> Node {
        let grid = LineGrid3D::new()
            .with_spacing(spacing)
            .with_plane(rerun::components::Plane3D::new([0.0, 0.0, 1.0], z))
            .with_color(rerun::Color::from_unmultiplied_rgba(
                rgba[0], rgba[1], rgba[2], rgba[3],
            ));
        self.with_property("LineGrid3D", grid)
    }

    /// A time-series view whose time axis spans all the data (instead of
    /// the viewer's default, which may open on a window around the cursor).
    pub(crate) fn with_whole_time_axis(self) -> Node {
        let axis = TimeAxis::new().with_view_range(rerun::datatypes::TimeRange {
            start: rerun::datatypes::TimeRangeBoundary::Infinite,
            end: rerun::datatypes::TimeRangeBoundary::Infinite,
        });
        self.with_property("TimeAxis", axis)
    }

    /// A time-series view with its legend in the top-right corner, or none.
    pub(crate) fn with_legend(self, visible: bool) -> Node {
        let legend = PlotLegend::new()
            .with_corner(Corner2D::RightTop)
            .with_visible(visible);
        self.with_property("PlotLegend", legend)
    }

    fn with_property(
        mut self,
        name: &'static str,
        arch: impl AsComponents + Send + Sync + 'static,
    ) -> Node {
        if let Node::View { properties, .. } = &mut self {
            properties.push((name, Arc::new(arch)));
        }
        self
    }

    /// Show everything from -∞ to the cursor on these timelines.
    pub(crate) fn accumulating(mut self, timelines: &[&'static str]) -> Node {
        if let Node::View { accumulate_on, .. } = &mut self {
            accumulate_on.extend_from_slice(timelines);
        }
        self
    }

    /// Replace the contents queries (`+ path/**`, `- path`), relative to the origin.
    pub(crate) fn with_contents(mut self, queries: &[&str]) -> Node {
        if let Node::View { contents, .. } = &mut self {
            *contents = queries.iter().map(|q| (*q).to_owned()).collect();
        }
        self
    }

    /// A horizontal container.
    pub(crate) fn horizontal(children: Vec<Node>, shares: Vec<f32>) -> Node {
        Node::Container {
            kind: ContainerKind::Horizontal,
            name: None,
            children,
            shares,
        }
    }

    /// A vertical container.
    pub(crate) fn vertical(children: Vec<Node>, shares: Vec<f32>) -> Node {
        Node::Container {
            kind: ContainerKind::Vertical,
            name: None,
            children,
            shares,
        }
    }
}

/// A deterministic UUID-shaped id from a name.
fn id_of(name: &str) -> [u8; 16] {
    // FNV-1a 128 is overkill; two independent 64-bit FNV-1a hashes suffice.
    let fnv = |seed: u64| {
        let mut h = 0xcbf2_9ce4_8422_2325_u64 ^ seed;
        for b in name.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let mut bytes = [0u8; 16];
    bytes[..8].copy_from_slice(&fnv(0x6875_736b_7973_696d).to_be_bytes());
    bytes[8..].copy_from_slice(&fnv(0x7265_7275_6e5f_6270).to_be_bytes());
    bytes[6] = (bytes[6] & 0x0f) | 0x40; // version 4 layout
    bytes[8] = (bytes[8] & 0x3f) | 0x80; // RFC 4122 variant
    bytes
}

fn uuid_string(b: &[u8; 16]) -> String {
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// Log `node` (and its children) into the blueprint stream; returns its
/// blueprint path and id.
fn log_node(
    bp: &RecordingStream,
    node: &Node,
    key: &str,
) -> RecordingStreamResult<(String, [u8; 16])> {
    match node {
        Node::View {
            class,
            name,
            origin,
            contents,
            accumulate_on,
            properties,
        } => {
            let id = id_of(&format!("view:{key}:{name}"));
            let path = format!("view/{}", uuid_string(&id));
            bp.log(
                format!("{path}/ViewContents"),
                &ViewContents::new(contents.iter().map(|q| QueryExpression(q.as_str().into()))),
            )?;
            bp.log(
                path.as_str(),
                &ViewBlueprint::new(ViewClass((*class).into()))
                    .with_display_name(name.as_str())
                    .with_space_origin(origin.as_str()),
            )?;
            if !accumulate_on.is_empty() {
                let ranges = accumulate_on.iter().map(|t| {
                    VisibleTimeRange(rerun::datatypes::VisibleTimeRange {
                        timeline: (*t).into(),
                        range: rerun::datatypes::TimeRange {
                            start: rerun::datatypes::TimeRangeBoundary::Infinite,
                            end: rerun::datatypes::TimeRangeBoundary::AT_CURSOR,
                        },
                    })
                });
                bp.log(
                    format!("{path}/VisibleTimeRanges"),
                    &VisibleTimeRanges::new(ranges),
                )?;
            }
            for (prop, arch) in properties {
                bp.log(format!("{path}/{prop}"), arch.as_ref())?;
            }
            Ok((path, id))
        }
        Node::Container {
            kind,
            name,
            children,
            shares,
        } => {
            let id = id_of(&format!("container:{key}"));
            let mut child_paths = Vec::with_capacity(children.len());
            for (i, child) in children.iter().enumerate() {
                let (p, _) = log_node(bp, child, &format!("{key}/{i}"))?;
                child_paths.push(IncludedContent(p.as_str().into()));
            }
            let mut arch = ContainerBlueprint::new(*kind).with_contents(child_paths);
            if let Some(n) = name {
                arch = arch.with_display_name(n.as_str());
            }
            if !shares.is_empty() {
                let f = |s: &f32| rerun::datatypes::Float32(*s);
                arch = match kind {
                    ContainerKind::Vertical => {
                        arch.with_row_shares(shares.iter().map(|s| RowShare(f(s))))
                    }
                    _ => arch.with_col_shares(shares.iter().map(|s| ColumnShare(f(s)))),
                };
            }
            let path = format!("container/{}", uuid_string(&id));
            bp.log(path.as_str(), &arch)?;
            Ok((path, id))
        }
    }
}

/// Send a blueprint with `root` as its layout and `timeline` selected in the
/// time panel, active immediately and the default for `app_id`.
pub(crate) fn send(
    rec: &RecordingStream,
    app_id: &'static str,
    root: &Node,
    timeline: &str,
) -> RecordingStreamResult<()> {
    let bp_name = format!("{app_id}-blueprint:{timeline}");
    let (bp, storage) = RecordingStreamBuilder::new(app_id)
        .recording_id(uuid_string(&id_of(&bp_name)))
        .blueprint()
        .enabled(true)
        .memory()?;
    bp.set_log_time_enabled(false);
    bp.set_log_tick_enabled(false);
    // The viewer identifies blueprint data by this timeline.
    bp.set_time_sequence("blueprint", 0);
    let root = match root {
        Node::View { .. } => Node::horizontal(vec![root.clone()], Vec::new()),
        Node::Container { .. } => root.clone(),
    };
    let (_, root_id) = log_node(&bp, &root, "root")?;
    bp.log(
        "viewport",
        &ViewportBlueprint::new()
            .with_root_container(RootContainer(rerun::datatypes::Uuid { bytes: root_id }))
            .with_auto_layout(AutoLayout(true.into()))
            .with_auto_views(AutoViews(false.into())),
    )?;
    bp.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_timeline(TimelineName(timeline.into()))
            // Open at the latest time: a finished run shows its whole
            // trajectories at once; a live one follows the data.
            .with_play_state(PlayState::Following)
            // The simplified panel: play controls and a time bar.
            .with_state(PanelState::Collapsed),
    )?;
    // The views get the whole window; the user can open the panels.
    for panel in ["blueprint_panel", "selection_panel"] {
        bp.log(
            panel,
            &PanelBlueprint::new().with_state(PanelState::Collapsed),
        )?;
    }
    bp.flush_blocking().ok();
    let msgs = storage.take();
    let Some(blueprint_id) = msgs.iter().find_map(|m| match m {
        LogMsg::SetStoreInfo(info) => Some(info.info.store_id.clone()),
        _ => None,
    }) else {
        // A disabled blueprint stream produces nothing: send nothing.
        return Ok(());
    };
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_deterministic_and_distinct() {
        assert_eq!(id_of("a"), id_of("a"));
        assert_ne!(id_of("a"), id_of("b"));
        let s = uuid_string(&id_of("view:x"));
        assert_eq!(s.len(), 36);
        assert_eq!(s.as_bytes()[14], b'4');
    }
}
