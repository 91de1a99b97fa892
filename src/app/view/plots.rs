//! The PV loops and the Wiggers diagram. Live traces are borrowed from the
//! ring buffers (`PlotPoints::Borrowed`); only the short ESPVR/EDPVR lines are
//! computed per frame.

use egui::{Color32, Ui};
use egui_plot::{GridInput, GridMark, Line, LineStyle, Plot, PlotPoint, PlotPoints, Points, Span, VLine};

use super::palette::{BASELINE_GREY, COLORS, ramp_color};
use super::pieces::Pieces;
use crate::app::commands::Command;
use crate::app::state::core::{BeatMark, Core};
use crate::app::state::traces::{Channel, Group, Heart, SAMPLE_INTERVAL_S, Source};
use crate::sim::beat::ValveTimes;
use crate::sim::elements::CompartmentLaw;
use crate::sim::network::Roles;
use crate::sim::units::mmhg_to_kpa;

/// Phase shading: (name, colour).
const PHASES: [(&str, Color32); 4] = [
    ("isovolumic contraction", Color32::from_rgba_premultiplied(60, 40, 0, 40)),
    ("ejection", Color32::from_rgba_premultiplied(60, 0, 0, 40)),
    ("isovolumic relaxation", Color32::from_rgba_premultiplied(0, 20, 60, 40)),
    ("filling", Color32::from_rgba_premultiplied(0, 50, 10, 40)),
];
/// The phase index of diastasis with the inflow valve shut (filling that
/// stopped before the next contraction: a slow rate, tamponade's stiff
/// pericardium, a model without atria): past [`PHASES`], so it is left
/// unshaded and unkeyed, between the dashed line of the valve's closing and
/// the contraction.
const DIASTASIS: usize = PHASES.len();

/// The names of phases 0 and 2 while a valve leaks (they are not isovolumic then).
const LEAKING_PHASES: [&str; 2] = ["contraction, valves shut (leaking)", "relaxation, valves shut (leaking)"];
/// The phases' short names, for a narrow plot column.
const SHORT_PHASES: [&str; 4] = ["IVC", "ejection", "IVR", "filling"];
const SHORT_LEAKING_PHASES: [&str; 2] = ["contraction (leak)", "relaxation (leak)"];
/// A plot column narrower than this \[points\] keys the phases by their short names.
const SHORT_PHASE_NAMES_BELOW_PT: f32 = 640.0;

impl Pieces<'_> {
    /// Draws the PV loops above the stacked Wiggers plots.
    pub fn plots(&mut self, ui: &mut Ui) {
        let Ok(core) = self.core.try_borrow() else { return };
        let unit = self.settings.pressure_unit.symbol();
        let height = ui.available_height();
        let width = ui.available_width();
        // Embed mode may show the loops or the Wiggers diagram alone.
        let (show_pv, show_wiggers) = self.view.plots.shows();
        // The loops take a third of the height, but never so much that the
        // Wiggers diagram below (its key rows as tall as they were last frame,
        // a tab row, one readable plot) falls under MIN_WIGGERS_PLOT_PT.
        let remembered =
            |ui: &Ui, id: &str, default: f32| ui.data(|d| d.get_temp(egui::Id::unique(id))).unwrap_or(default);
        let pv_key_height = remembered(ui, PV_KEY_HEIGHT_ID, 24.0);
        let wiggers_needs =
            remembered(ui, WIGGERS_KEY_HEIGHT_ID, 48.0) + ui.spacing().interact_size.y + MIN_WIGGERS_PLOT_PT + 40.0;
        let pv_height = if show_wiggers {
            (height * 0.36).max(160.0).min(height - pv_key_height - wiggers_needs).max(MIN_PV_PLOT_PT)
        } else {
            (height - 40.0).max(160.0)
        };
        let n_pv = core.traces.pv.len().max(1);
        let period = core.sim.state().clock.beat_period;
        let loop_samples = (period / SAMPLE_INTERVAL_S).round() as usize + 1;
        let ui_dark = ui.visuals().dark_mode;
        if show_pv {
            if !core.traces.pv.is_empty() {
                let key = pv_key(ui, &core, self.baseline.is_some(), ui_dark);
                ui.data_mut(|d| d.insert_temp(egui::Id::unique(PV_KEY_HEIGHT_ID), key.height()));
                self.layout.key_rects.push(key);
            }
            ui.horizontal(|ui| {
                for (k, pv) in core.traces.pv.iter().enumerate() {
                    let (espvr, edpvr) = pv_lines(&core, pv.chamber, pv.ring.tail(loop_samples), core.traces.kpa);
                    let baseline = self.baseline.as_ref().and_then(|b| b.pv.get(k));
                    // The occlusion's loops belong to the left ventricle (the first PV plot).
                    let family = (k == 0).then_some(&core.traces.family).filter(|f| !f.is_empty());
                    // The key is the row above (`pv_key`): a legend inside the plot
                    // hides the occlusion's loops and fit, or a loop's corner.
                    let shown = pv_plot(
                        ("pv", k),
                        width / n_pv as f32 - 8.0,
                        pv_height,
                        pv_axis_label(ui, &pv.label, unit, pv_height),
                    )
                    .show(ui, |plot| {
                        if let Some(b) = baseline {
                            plot.line(Line::new("baseline", PlotPoints::Borrowed(b)).color(BASELINE_GREY).width(2.0));
                        }
                        plot.line(
                            Line::new("ESPVR", PlotPoints::from(espvr))
                                .style(LineStyle::dashed_dense())
                                .color(COLORS[4]),
                        );
                        plot.line(
                            Line::new("EDPVR", PlotPoints::from(edpvr))
                                .style(LineStyle::dashed_dense())
                                .color(COLORS[2]),
                        );
                        if let Some(family) = family {
                            draw_family(plot, family, ui_dark);
                        }
                        plot.line(
                            Line::new(format!("{} loop", pv.label), PlotPoints::Borrowed(pv.ring.tail(loop_samples)))
                                .color(COLORS[k % COLORS.len()])
                                .width(2.5),
                        );
                        if let Some(p) = pv.ring.last() {
                            plot.points(
                                Points::new("", PlotPoints::from(vec![[p.x, p.y]])).radius(6.0).color(ink(ui_dark)),
                            );
                        }
                    });
                    self.layout.plot_rects.push(shown.response.rect);
                }
                if core.traces.pv.is_empty() {
                    ui.label("This model has no ventricle: no pressure–volume loop.");
                }
            });
        }
        let drawn = if show_wiggers { self.wiggers(ui, &core) } else { WiggersDrawn::default() };
        drop(core);
        self.queue.extend(drawn.commands);
        self.layout.wiggers_heights = drawn.heights;
        self.layout.plot_rects.extend(drawn.plot_rects);
        self.layout.key_rects.extend(drawn.key_rects);
    }

    /// The stacked Wiggers plots of the heart chosen ([`Heart`]); returns the
    /// commands its selectors queued and where it drew.
    fn wiggers(&self, ui: &mut Ui, core: &Core) -> WiggersDrawn {
        let mut queue = Vec::new();
        let mut heights = Vec::new();
        let mut plot_rects = Vec::new();
        let mut key_rects = Vec::new();
        let heart = self.settings.wiggers;
        let has_right = core.traces.channels.iter().any(|c| c.heart == Some(Heart::Right));
        let heart = if has_right { heart } else { Heart::Left };
        let now = core.sim.state().time;
        let period = core.sim.state().clock.beat_period;
        let window = f64::from(self.settings.beats_shown) * period;
        let x0 = now - window;
        let samples = (window / SAMPLE_INTERVAL_S).ceil() as usize + 1;
        let link = egui::Id::unique("wiggers_time");
        let unit = self.settings.pressure_unit.symbol();
        let groups: Vec<(Group, String)> = [
            // Short symbols: a rotated label longer than its plot (≈ 90 points with
            // four plots) runs into the next plot's label.
            (Group::Pressure, format!("P [{unit}]")),
            (Group::Volume, "V [ml]".to_string()),
            (Group::Flow, "Q [ml/s]".to_string()),
            (Group::Septum, "V_spt [ml]".to_string()),
        ]
        .into_iter()
        .filter(|(group, _)| core.traces.channels.iter().any(|c| c.group == *group && c.shown_in(heart)))
        .collect();
        let colors = channel_colors(core.sim.network().roles(), &core.traces.channels);
        let marks = phase_marks(core, x0, now, heart);
        let key = ui.horizontal_wrapped(|ui| {
            if has_right {
                for (h, name) in [(Heart::Left, "Left heart"), (Heart::Right, "Right heart")] {
                    if ui.selectable_label(heart == h, name).clicked() && heart != h {
                        queue.push(Command::SetWiggers(h));
                    }
                }
                ui.separator();
            }
            ui.small("Phases:");
            // With a leaking valve the "isovolumic" phases are not: the volume
            // moves through the leak while both valves are shut.
            let metrics = core.metrics();
            let keys = if heart == Heart::Right { ["tr_rf", "pr_rf"] } else { ["mr_rf", "ar_rf"] };
            let leaks = keys.map(|k| metrics.get(k).copied().flatten().is_some_and(|v| v > 1e-3));
            // In a narrow plot column (presenter mode at 1280 points) the short
            // names, so the key does not take the Wiggers plot's height.
            let short = ui.available_width() < SHORT_PHASE_NAMES_BELOW_PT;
            for (k, (name, color)) in PHASES.into_iter().enumerate() {
                let leaking = (k == 0 || k == 2) && leaks.iter().any(|&l| l);
                let name = match (leaking, short) {
                    (true, false) => LEAKING_PHASES[k / 2],
                    (true, true) => SHORT_LEAKING_PHASES[k / 2],
                    (false, true) => SHORT_PHASES[k],
                    (false, false) => name,
                };
                swatch_item(ui, 14.0, name, |painter, rect| {
                    painter.rect_filled(rect, 2.0, color.gamma_multiply(2.5));
                });
            }
            let dashed = if short { "· dashed: valve" } else { "· dashed: a valve opens or closes" };
            ui.add(egui::Label::new(egui::RichText::new(dashed).small()).extend())
                .on_hover_text("dashed lines: a valve opens or closes; IVC, IVR: isovolumic contraction, relaxation");
            // One key for the stacked plots, above them (a legend inside a plot of
            // ≈ 90 points hides its traces): a colour means one compartment in every
            // plot, and its valve's flow. In the same wrapping rows as the phases,
            // so a narrow window spends no more lines on keys than their text needs.
            ui.separator();
            let mut key: Vec<(Color32, Vec<&str>)> = Vec::new();
            for (c, &color) in core.traces.channels.iter().zip(&colors).filter(|(c, _)| c.shown_in(heart)) {
                match key.iter_mut().find(|(k, _)| *k == color) {
                    Some((_, names)) if !names.contains(&c.label.as_str()) => names.push(&c.label),
                    Some(_) => {}
                    None => key.push((color, vec![&c.label])),
                }
            }
            if self.baseline.is_some() {
                key.push((BASELINE_GREY, vec!["baseline"]));
            }
            for (color, names) in key {
                // Narrow: the compartment alone (its valve's flow has its colour).
                let shown = if short { names.iter().take(1).copied().collect::<Vec<_>>() } else { names.clone() };
                key_entry(ui, color, false, &shown.join(" / "));
            }
        });
        let key = key.response.rect;
        ui.data_mut(|d| d.insert_temp(egui::Id::unique(WIGGERS_KEY_HEIGHT_ID), key.height()));
        key_rects.push(key);
        // Too little height for every plot at a readable size: the pressures and
        // one more plot picked by tabs, or (shorter still) one plot picked by tabs.
        let room = ui.available_height() - 40.0;
        let fit = (room / MIN_WIGGERS_PLOT_PT).floor().max(1.0) as usize;
        let groups = if groups.len() > fit {
            let single = fit < 2;
            let offered: Vec<&(Group, String)> =
                groups.iter().filter(|(g, _)| single || *g != Group::Pressure).collect();
            let default = if single { Group::Pressure } else { Group::Volume };
            let picked = self.wiggers_tab.filter(|t| offered.iter().any(|(g, _)| g == t)).unwrap_or(default);
            let tabs = ui.horizontal_wrapped(|ui| {
                ui.small(if single { "Plot:" } else { "Below the pressures:" });
                for (g, _) in offered {
                    if ui.selectable_label(*g == picked, group_name(*g)).clicked() && *g != picked {
                        queue.push(Command::SetWiggersTab(*g));
                    }
                }
            });
            key_rects.push(tabs.response.rect);
            groups.into_iter().filter(|(g, _)| *g == picked || (!single && *g == Group::Pressure)).collect()
        } else {
            groups
        };
        let n_plots = groups.len().max(1);
        let plot_height = ((ui.available_height() - 12.0) / n_plots as f32).max(60.0);
        let dark = ui.visuals().dark_mode;
        for (g, (group, label)) in groups.into_iter().enumerate() {
            let channels: Vec<_> = core
                .traces
                .channels
                .iter()
                .zip(&colors)
                .filter(|(c, _)| c.group == group && c.shown_in(heart))
                .collect();
            if channels.is_empty() {
                continue;
            }
            let baseline: Vec<&[PlotPoint]> = self
                .baseline
                .as_ref()
                .map(|b| {
                    b.shifted
                        .iter()
                        .filter(|(gr, h, _)| *gr == group && h.is_none_or(|h| h == heart))
                        .map(|(_, _, p)| p.as_slice())
                        .collect()
                })
                .unwrap_or_default();
            // A flat trace (a stopped heart) would autoscale to a sliver and its
            // axis to a dozen digits: keep a minimum span.
            let values = channels.iter().flat_map(|(c, _)| c.ring.tail(samples)).map(|p| p.y);
            let plot =
                with_min_span(nice_axes(Plot::new(("wiggers", g))), values, min_axis_span(group, core.traces.kpa));
            let last = g + 1 == n_plots;
            heights.push(plot_height);
            let shown = plot
                .height(plot_height)
                .link_axis(link, [true, false])
                .link_cursor(link, [true, false])
                .y_axis_label(label)
                .y_axis_min_width(56.0)
                .x_axis_label(if last { "time [s]" } else { "" })
                .show_x(true)
                .allow_drag([false, true])
                .allow_zoom([false, true])
                .show(ui, |plot| {
                    plot.set_plot_bounds_x(x0..=now);
                    for (start, end, phase, _) in &marks {
                        let color = PHASES.get(*phase).map_or(Color32::TRANSPARENT, |p| p.1);
                        // Half as strong on a dark background, where the same tint
                        // swamps the traces drawn over it.
                        let color = if dark { color.gamma_multiply(0.5) } else { color };
                        plot.span(Span::new("", *start..=*end).fill(color).border_width(0.0));
                    }
                    // Valve events: every phase boundary but the beat's start (inside filling)
                    // is a valve opening or closing.
                    for (start, _, _, _) in marks.iter().filter(|m| m.0 > x0 && m.3) {
                        plot.vline(
                            VLine::new("", *start).color(Color32::from_gray(120)).style(LineStyle::dashed_loose()),
                        );
                    }
                    for b in &baseline {
                        plot.line(Line::new("baseline", PlotPoints::Borrowed(b)).color(BASELINE_GREY).width(1.5));
                    }
                    for &(c, &color) in &channels {
                        plot.line(
                            Line::new(c.label.clone(), PlotPoints::Borrowed(c.ring.tail(samples)))
                                .color(color)
                                .width(2.0),
                        );
                    }
                });
            plot_rects.push(shown.response.rect);
        }
        WiggersDrawn { commands: queue, heights, plot_rects, key_rects }
    }
}

/// What [`HaemoApp::wiggers`] drew: the commands its selectors queued, the
/// plots' heights and rectangles, its key and tab rows' rectangles.
#[derive(Default)]
struct WiggersDrawn {
    commands: Vec<Command>,
    heights: Vec<f32>,
    plot_rects: Vec<egui::Rect>,
    key_rects: Vec<egui::Rect>,
}

/// Where the last frame's key rows' heights are remembered (egui temp data).
const PV_KEY_HEIGHT_ID: &str = "pv_key_height";
const WIGGERS_KEY_HEIGHT_ID: &str = "wiggers_key_height";

/// The loops' plot is never shorter than this \[points\] (when the Wiggers
/// diagram needs the height).
pub const MIN_PV_PLOT_PT: f32 = 100.0;

/// The height below which a Wiggers plot is too small to read on a projector
/// \[points\]: fewer plots are stacked (tabs pick the second).
pub const MIN_WIGGERS_PLOT_PT: f32 = 110.0;

/// A Wiggers plot's name on its tab.
fn group_name(group: Group) -> &'static str {
    match group {
        Group::Pressure => "Pressures",
        Group::Volume => "Volume",
        Group::Flow => "Flows",
        Group::Septum => "Septum",
    }
}

/// The smallest y span a Wiggers plot shows (flat traces keep a readable axis).
fn min_axis_span(group: Group, kpa: bool) -> f64 {
    match group {
        Group::Pressure if kpa => 0.5,
        Group::Pressure => 4.0,
        Group::Volume | Group::Septum => 4.0,
        Group::Flow => 20.0,
    }
}

/// Every trace's colour, in channel order: [`role_color`], else the next
/// palette colour within its plot.
fn channel_colors(roles: Roles, channels: &[Channel]) -> Vec<Color32> {
    let mut in_group: Vec<(Group, usize)> = Vec::new();
    channels
        .iter()
        .map(|c| {
            let k = match in_group.iter_mut().find(|(g, _)| *g == c.group) {
                Some((_, n)) => {
                    *n += 1;
                    *n - 1
                }
                None => {
                    in_group.push((c.group, 1));
                    0
                }
            };
            role_color(roles, c.source).unwrap_or(COLORS[k % COLORS.len()])
        })
        .collect()
}

/// A trace's colour from what it shows, so a compartment keeps its colour in
/// every Wiggers plot and matches its PV loop: the left ventricle red and the
/// right blue (as their loops), arteries purple, the atrial side green; a
/// valve's flow takes the colour of the compartment it leads to or from (aortic
/// ~ aorta, mitral ~ pulmonary veins); the septum orange, the pericardium
/// brown. `None` for a trace with no heart role (single compartments).
fn role_color(roles: Roles, source: Source) -> Option<Color32> {
    let sides = [roles.left, roles.right];
    let compartment = |i: usize| {
        if roles.left.is_some_and(|side| side.ventricle == i) {
            return Some(COLORS[0]);
        }
        if roles.right.is_some_and(|side| side.ventricle == i) {
            return Some(COLORS[1]);
        }
        sides.iter().flatten().find_map(|side| {
            if side.artery == Some(i) {
                Some(COLORS[3])
            } else if side.atrium == Some(i) {
                Some(COLORS[2])
            } else {
                None
            }
        })
    };
    match source {
        Source::Pressure(i) | Source::Volume(i) => compartment(i),
        Source::Flow(j) => sides.iter().flatten().find_map(|side| {
            if side.outflow == Some(j) {
                Some(COLORS[3])
            } else if side.inflow == Some(j) {
                Some(COLORS[2])
            } else {
                None
            }
        }),
        Source::SeptalVolume => Some(COLORS[4]),
        Source::PericardialPressure => Some(COLORS[5]),
    }
}

/// Black on light, white on dark: the now-marker and the occlusion's fit.
fn ink(dark: bool) -> Color32 {
    if dark { Color32::WHITE } else { Color32::BLACK }
}

/// One entry of a key row: a short line (dashed or solid) in the trace's colour, then its name.
fn key_entry(ui: &mut Ui, color: Color32, dashed: bool, name: &str) {
    swatch_item(ui, 18.0, name, |painter, rect| {
        let (a, b) = (rect.left_center(), rect.right_center());
        let stroke = egui::Stroke::new(2.5, color);
        if dashed {
            painter.extend(egui::Shape::dashed_line(&[a, b], stroke, 5.0, 3.0));
        } else {
            painter.line_segment([a, b], stroke);
        }
    });
}

/// A swatch (`paint` draws it in its `swatch_width` × line-height rect) and
/// its name in small text, allocated as one item: a wrapping key row moves
/// the pair to the next line whole, never a swatch at one line's end and its
/// name at the next one's start, nor a name broken in two.
fn swatch_item(ui: &mut Ui, swatch_width: f32, name: &str, paint: impl FnOnce(&egui::Painter, egui::Rect)) {
    let font = egui::TextStyle::Small.resolve(ui.style());
    let color = ui.visuals().text_color();
    let galley = ui.painter().layout_no_wrap(name.to_string(), font, color);
    let gap = ui.spacing().item_spacing.x;
    let height = galley.size().y.max(12.0);
    let size = egui::vec2(swatch_width + gap + galley.size().x, height);
    let (rect, response) = ui.allocate_exact_size(size, egui::Sense::hover());
    let swatch = egui::Rect::from_center_size(
        egui::pos2(rect.left() + swatch_width / 2.0, rect.center().y),
        egui::vec2(swatch_width, 12.0_f32.min(height)),
    );
    paint(ui.painter(), swatch);
    let text_at = egui::pos2(rect.left() + swatch_width + gap, rect.center().y - galley.size().y / 2.0);
    ui.painter().galley(text_at, galley, color);
    response.widget_info(|| egui::WidgetInfo::labeled(egui::accesskit::Role::Label, ui.is_enabled(), name));
}

/// The PV plots' key, one row above them: each loop, the ESPVR and EDPVR,
/// the baseline and the occlusion's loops and fit when they are drawn.
fn pv_key(ui: &mut Ui, core: &Core, baseline: bool, dark: bool) -> egui::Rect {
    ui.horizontal_wrapped(|ui| {
        for (k, pv) in core.traces.pv.iter().enumerate() {
            key_entry(ui, COLORS[k % COLORS.len()], false, &format!("{} loop", pv.label));
        }
        key_entry(ui, COLORS[4], true, "ESPVR (Ees)");
        key_entry(ui, COLORS[2], true, "EDPVR");
        if baseline {
            key_entry(ui, BASELINE_GREY, false, "baseline");
        }
        let family = &core.traces.family;
        if !family.is_empty() {
            key_entry(ui, ramp_color(0, 2), false, "occlusion loops (violet to teal)");
            if let Some(fit) = &family.fit {
                key_entry(ui, ink(dark), false, &format!("ESPVR fit {:.3} mmHg/ml", fit.slope_mmhg_per_ml));
            }
        }
        ui.small("· dot: now");
    })
    .response
    .rect
}

/// The occlusion's loops in a colour ramp, their end-systolic points and the fitted ESPVR.
fn draw_family<'a>(plot: &mut egui_plot::PlotUi<'a>, family: &'a crate::app::state::traces::LoopFamily, dark: bool) {
    let n = family.planned.max(family.loops.len());
    for (i, loop_) in family.loops.iter().enumerate() {
        plot.line(Line::new("occlusion loops", PlotPoints::Borrowed(loop_)).color(ramp_color(i, n)).width(1.5));
    }
    let ink = ink(dark);
    if let Some(fit) = &family.fit {
        let name = format!("ESPVR fit {:.3} mmHg/ml", fit.slope_mmhg_per_ml);
        plot.line(Line::new(name, PlotPoints::Borrowed(&fit.line)).color(ink).width(2.5));
    }
    if !family.es_points.is_empty() {
        plot.points(
            // No legend entry: the diamonds sit on the fitted line.
            Points::new("", PlotPoints::Borrowed(&family.es_points))
                .radius(5.0)
                .shape(egui_plot::MarkerShape::Diamond)
                .filled(true)
                .color(ink),
        );
    }
}

/// The PV plot's pressure axis label: "LV pressure [mmHg]", or "LV P [mmHg]"
/// when the long one is taller than the plot (turned on its side, it stood
/// above the plot, over the key).
fn pv_axis_label(ui: &Ui, chamber: &str, unit: &str, plot_height: f32) -> String {
    fitting_y_label(ui, format!("{chamber} pressure [{unit}]"), format!("{chamber} P [{unit}]"), plot_height)
}

/// `long` as a y-axis label if, turned on its side, it fits the plot's
/// height, else `short`: a longer label runs past the plot's top, over the
/// key or off the panel.
pub fn fitting_y_label(ui: &Ui, long: String, short: String, plot_height: f32) -> String {
    let font = ui.style().text_styles.get(&egui::TextStyle::Body).cloned().unwrap_or_default();
    let width = ui.ctx().fonts_mut(|f| f.layout_no_wrap(long.clone(), font, Color32::WHITE).size().x);
    // The x axis (ticks and its label) takes about 40 points of the height.
    if width <= plot_height - 40.0 { long } else { short }
}

/// A pressure–volume plot: volume \[ml\] across, `pressure_label` up, both axes
/// from 0 and 1–2–5 grids (the live loops and the compare view share it).
pub fn pv_plot<'a>(id: impl egui::AsIdSalt, width: f32, height: f32, pressure_label: String) -> Plot<'a> {
    nice_axes(Plot::new(id))
        .width(width)
        .height(height)
        .x_axis_label("volume [ml]")
        .y_axis_label(pressure_label)
        .include_x(0.0)
        .include_y(0.0)
}

/// `plot` with a y span of at least `span` (in the values' unit) about the
/// middle of `values`: a flat trace (a stopped heart, a steady state's trend)
/// would autoscale to a sliver and its axis to a dozen digits.
pub fn with_min_span<'a>(plot: Plot<'a>, values: impl IntoIterator<Item = f64>, span: f64) -> Plot<'a> {
    match min_span_bounds(values, span) {
        Some((lo, hi)) => plot.include_y(lo).include_y(hi),
        None => plot,
    }
}

/// The bounds [`with_min_span`] adds: `None` when the finite values already
/// span `span`, or there are none.
fn min_span_bounds(values: impl IntoIterator<Item = f64>, span: f64) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let mid = 0.5 * (lo + hi);
    (hi - lo < span && mid.is_finite()).then_some((mid - 0.5 * span, mid + 0.5 * span))
}

/// 1–2–5 grids ([`nice_grid_x`], [`nice_grid_y`]) with tick labels to match
/// ([`tick_label`]) on both axes: every plot of the app uses it.
pub fn nice_axes(plot: Plot<'_>) -> Plot<'_> {
    plot.x_grid_spacer(nice_grid_x).y_grid_spacer(nice_grid_y).x_axis_formatter(tick_label).y_axis_formatter(tick_label)
}

/// A tick label with as many decimals as its step needs: one for 0.5 and 0.2,
/// two for 0.05 (egui_plot's default rounds log10(0.5) to zero decimals, so
/// ticks 0.5 apart read "−2, −2, −1, −0, 0"), and never "−0".
pub fn tick_label(mark: GridMark, _range: &std::ops::RangeInclusive<f64>) -> String {
    let decimals = (-mark.step_size.abs().log10() - 1e-9).ceil().clamp(0.0, 12.0);
    let text = format!("{:.*}", decimals as usize, mark.value);
    match text.strip_prefix('-') {
        Some(magnitude) if magnitude.chars().all(|c| c == '0' || c == '.') => magnitude.to_string(),
        _ => text,
    }
}

/// Grid for a horizontal axis: see [`nice_grid`]; labels ≥ 80 points apart.
pub fn nice_grid_x(input: GridInput) -> Vec<GridMark> {
    nice_grid(input, 10.0)
}

/// Grid for a vertical axis: see [`nice_grid`]; labels ≥ 32 points apart.
pub fn nice_grid_y(input: GridInput) -> Vec<GridMark> {
    nice_grid(input, 4.0)
}

/// Grid lines whose labelled step is a 1–2–5 value (…, 0.1, 0.2, 0.5, 1, 2, 5, …):
/// egui_plot's default powers of ten can jump from 0.1 s to 1 s on a narrow plot and
/// leave an axis with one number. The labelled (thickest) step L is the smallest
/// 1–2–5 value at least `label_factor` × the minimum line spacing
/// (`input.base_step_size`, 8 points), so labels are evenly spaced and readable; the
/// two thinner levels divide it (L/10, L/2 for L = 1·10ⁿ or 2·10ⁿ; L/10, L/5 for 5·10ⁿ)
/// and stay too close for egui_plot to label, so labels never mix two steps.
pub fn nice_grid(input: GridInput, label_factor: f64) -> Vec<GridMark> {
    let base = input.base_step_size.abs() * label_factor;
    let (lo, hi) = input.bounds;
    if !(base > 0.0 && base.is_finite() && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let magnitude = 10f64.powf(base.log10().floor());
    let Some((mantissa, labelled)) =
        [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| (m, m * magnitude)).find(|(_, s)| *s >= base * (1.0 - 1e-9))
    else {
        return Vec::new();
    };
    let medium = labelled / if mantissa == 5.0 { 5.0 } else { 2.0 };
    let fine = labelled / 10.0;
    let (first, last) = ((lo.min(hi) / fine).ceil(), (lo.max(hi) / fine).floor());
    // A few hundred marks at most on any real plot; refuse absurd ranges.
    if last - first >= 10_000.0 {
        return Vec::new();
    }
    let multiple = |v: f64, step: f64| ((v / step).round() * step - v).abs() < step * 1e-6;
    let count = (last - first).max(-1.0) as i64 + 1;
    (0..count)
        .map(|i| {
            let value = (first + i as f64) * fine;
            let step_size = if multiple(value, labelled) {
                labelled
            } else if multiple(value, medium) {
                medium
            } else {
                fine
            };
            GridMark { value, step_size }
        })
        .collect()
}

/// Phase intervals `(start, end, phase index, starts at a valve event)` inside
/// `[x0, now]`, from the recorded beats' valve events; the beat in progress
/// repeats the last beat's timing. A beat starts during filling, so its first
/// interval begins at the beat boundary, not at a valve event.
fn phase_marks(core: &Core, x0: f64, now: f64, heart: Heart) -> Vec<(f64, f64, usize, bool)> {
    let mut beats: Vec<BeatMark> = core.beats.iter().copied().collect();
    if let Some(last) = beats.last().copied() {
        beats.push(BeatMark { start: last.start + last.duration, ..last });
    }
    let mut out = Vec::new();
    for b in beats {
        let times = if heart == Heart::Right { b.right_times } else { b.times };
        let Some(t) = times else { continue };
        for (a, z, phase, valve) in beat_phase_spans(t, b.duration) {
            let (a, z) = ((b.start + a).max(x0), (b.start + z).min(now));
            if z > a {
                out.push((a, z, phase, valve));
            }
        }
    }
    out
}

/// One beat's phases as (from, to, phase index into [`PHASES`], starts at a
/// valve event), seconds from the beat's start, tiling [0, duration]. Each
/// valve event starts a phase (inflow closes: isovolumic contraction; outflow
/// opens: ejection; outflow closes: isovolumic relaxation; inflow opens:
/// filling), in whatever order the events fall in the beat: at a slow rate (or
/// in tamponade) the inflow valve shuts in diastasis, after this beat's
/// ejection and filling, so the beat ends in diastasis with the valves shut
/// ([`DIASTASIS`]: the ventricle is not contracting yet) and begins in
/// isovolumic contraction (the contraction starts with the beat). Empty if an
/// event is missing.
fn beat_phase_spans(t: ValveTimes, duration: f64) -> Vec<(f64, f64, usize, bool)> {
    let (Some(ic), Some(oo), Some(oc), Some(io)) = (t.inflow_close, t.outflow_open, t.outflow_close, t.inflow_open)
    else {
        return Vec::new();
    };
    let mut events = [(ic, 0), (oo, 1), (oc, 2), (io, 3)].map(|(at, phase)| (at.clamp(0.0, duration), phase));
    events.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The beat starts in the phase the cyclically last event began.
    let mut from = (0.0, events[3].1);
    let mut out = Vec::with_capacity(5);
    // The inflow valve shut after it opened in this beat: diastasis to the beat's end.
    let diastolic_close = ic > io;
    for (k, &(at, phase)) in events.iter().chain([(duration, 0)].iter()).enumerate() {
        if at > from.0 {
            let shown = if from.1 == 0 && k == 4 && diastolic_close { DIASTASIS } else { from.1 };
            out.push((from.0, at, shown, k > 0));
        }
        from = (at, phase);
    }
    out
}

/// ESPVR and EDPVR lines of a chamber over the volumes of its loop.
fn pv_lines(core: &Core, chamber: usize, loop_: &[PlotPoint], kpa: bool) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let Some(CompartmentLaw::Chamber(c)) = core.sim.network().compartment_laws().get(chamber) else {
        return (Vec::new(), Vec::new());
    };
    let conv = |p: f64| if kpa { mmhg_to_kpa(p) } else { p };
    let v_max = loop_.iter().map(|p| p.x).filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
    let p_max = loop_.iter().map(|p| p.y).filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
    if !v_max.is_finite() || !p_max.is_finite() {
        return (Vec::new(), Vec::new());
    }
    let v_top = v_max * 1.15;
    // ESPVR from Vd up to where it reaches 1.2× the loop's peak pressure.
    let v_es_end = if c.ees > 0.0 { (c.vd + 1.2 * p_max.max(1.0) / conv(c.ees)).min(v_top) } else { v_top };
    let espvr = vec![[c.vd, 0.0], [v_es_end, conv(c.espvr(v_es_end))]];
    let v_lo = 0.0_f64.min(c.vd);
    let edpvr = (0..=40)
        .map(|i| {
            let v = v_lo + (v_top - v_lo) * f64::from(i) / 40.0;
            [v, conv(c.edpvr.pressure(v))]
        })
        .filter(|p| p[1].is_finite() && p[1] <= 1.5 * p_max.max(1.0))
        .collect();
    (espvr, edpvr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn marks(bounds: (f64, f64), base_step_size: f64, factor: f64) -> Vec<GridMark> {
        nice_grid(GridInput { bounds, base_step_size }, factor)
    }

    fn labelled(m: &[GridMark]) -> Vec<f64> {
        let top = m.iter().map(|g| g.step_size).fold(0.0, f64::max);
        m.iter().filter(|g| g.step_size == top).map(|g| g.value).collect()
    }

    #[test]
    fn nice_grid_labels_one_even_one_two_five_step() {
        // A 0.75 s beat over 650 points: base 8 pt = 0.0092 s; labels ≥ 0.092 s → every 0.1 s.
        let m = marks((0.0, 0.75), 0.75 / 650.0 * 8.0, 10.0);
        let l = labelled(&m);
        assert_eq!(l.len(), 8);
        assert!(l.iter().enumerate().all(|(i, v)| (v - 0.1 * i as f64).abs() < 1e-12));
        // 0..170 mmHg over 250 points with the vertical factor: base 5.44 → 4 × = 21.8 → every 50.
        let l = labelled(&marks((0.0, 170.0), 170.0 / 250.0 * 8.0, 4.0));
        assert_eq!(l, vec![0.0, 50.0, 100.0, 150.0]);
        // 0..500 ml/s over 100 points: base 40 → 160 → every 200.
        let l = labelled(&marks((0.0, 500.0), 40.0, 4.0));
        assert_eq!(l, vec![0.0, 200.0, 400.0]);
        // The thinner levels divide the labelled step.
        let m = marks((0.0, 170.0), 5.44, 4.0);
        assert!(m.iter().all(|g| [5.0, 10.0, 50.0].contains(&g.step_size)));
    }

    #[test]
    fn a_flat_trace_gets_the_minimum_span_about_its_value() {
        assert_eq!(min_span_bounds([72.0, 72.0, 72.0], 10.0), Some((67.0, 77.0)));
        assert_eq!(min_span_bounds([70.0, f64::NAN, 74.0], 10.0), Some((67.0, 77.0)));
        // Wide enough already, or nothing finite: no bound added.
        assert_eq!(min_span_bounds([60.0, 95.0, 80.0], 10.0), None);
        assert_eq!(min_span_bounds([], 10.0), None);
        assert_eq!(min_span_bounds([f64::NAN, f64::INFINITY], 10.0), None);
    }

    #[test]
    fn phase_spans_tile_the_beat_in_any_event_order() {
        let times = |ic, oo, oc, io| ValveTimes {
            inflow_close: Some(ic),
            outflow_open: Some(oo),
            outflow_close: Some(oc),
            inflow_open: Some(io),
        };
        // Inflow closes early in the beat (the usual order): filling, then IVC …
        let usual = beat_phase_spans(times(0.02, 0.14, 0.29, 0.46), 0.75);
        assert_eq!(
            usual,
            vec![
                (0.0, 0.02, 3, false),
                (0.02, 0.14, 0, true),
                (0.14, 0.29, 1, true),
                (0.29, 0.46, 2, true),
                (0.46, 0.75, 3, true)
            ]
        );
        // … or in diastasis after filling (Smith at 50 bpm, tamponade): the beat
        // starts in IVC and ends in diastasis with the valves shut, not in IVC.
        let late = beat_phase_spans(times(1.07, 0.15, 0.36, 0.58), 1.2);
        assert_eq!(
            late,
            vec![
                (0.0, 0.15, 0, false),
                (0.15, 0.36, 1, true),
                (0.36, 0.58, 2, true),
                (0.58, 1.07, 3, true),
                (1.07, 1.2, DIASTASIS, true)
            ]
        );
        let missing = ValveTimes { inflow_open: None, ..times(0.1, 0.2, 0.3, 0.4) };
        assert!(beat_phase_spans(missing, 1.0).is_empty());
    }

    #[test]
    fn traces_keep_one_colour_per_compartment_and_differ_within_a_plot() {
        use crate::sim::{Network, presets};
        for model in presets::model_names() {
            let network = Network::new(presets::model(model).unwrap()).unwrap();
            let traces = crate::app::state::traces::Traces::for_network(&network, false);
            let roles = network.roles();
            let all = channel_colors(roles, &traces.channels);
            // Within each plot of each heart's Wiggers diagram.
            for (group, heart) in [Group::Pressure, Group::Volume, Group::Flow, Group::Septum]
                .into_iter()
                .flat_map(|g| [(g, Heart::Left), (g, Heart::Right)])
            {
                let colors: Vec<Color32> = traces
                    .channels
                    .iter()
                    .zip(&all)
                    .filter(|(c, _)| c.group == group && c.shown_in(heart))
                    .map(|(_, &k)| k)
                    .collect();
                let mut unique = colors.clone();
                unique.sort_by_key(|c| c.to_array());
                unique.dedup();
                assert_eq!(unique.len(), colors.len(), "{model} {group:?} {heart:?}: one colour per trace");
            }
            if let Some(left) = roles.left {
                // The LV's traces are the colour of the LV loop (COLORS[0]).
                assert_eq!(role_color(roles, Source::Pressure(left.ventricle)), Some(COLORS[0]), "{model}");
                assert_eq!(role_color(roles, Source::Volume(left.ventricle)), Some(COLORS[0]), "{model}");
            }
        }
    }

    #[test]
    fn tick_labels_carry_the_decimals_their_step_needs() {
        let label = |value, step_size| tick_label(GridMark { value, step_size }, &(0.0..=1.0));
        assert_eq!(label(-1.5, 0.5), "-1.5");
        assert_eq!(label(-0.5, 0.5), "-0.5");
        assert_eq!(label(-2.0, 0.5), "-2.0");
        assert_eq!(label(0.3, 0.1), "0.3");
        assert_eq!(label(0.4, 0.2), "0.4");
        assert_eq!(label(0.15, 0.05), "0.15");
        assert_eq!(label(150.0, 50.0), "150");
        assert_eq!(label(4.0, 1.0), "4");
        assert_eq!(label(-0.0, 1.0), "0");
        assert_eq!(label(-1e-17, 0.5), "0.0");
    }

    #[test]
    fn nice_grid_refuses_degenerate_input() {
        assert!(marks((0.0, 1.0), 0.0, 4.0).is_empty());
        assert!(marks((0.0, f64::NAN), 0.1, 4.0).is_empty());
        assert!(marks((0.0, 1e12), 1e-9, 4.0).is_empty());
        assert!(marks((1.0, 1.0), 0.5, 4.0).len() <= 1);
    }
}
