//! The Compare panel: the toolbar's toggle, the two pickers, the side-by-side
//! plots and the table (the comparison itself is [`crate::app::state::compare`]).

use egui::{Color32, RichText, Ui};
use egui_plot::{Line, LineStyle, Plot, PlotPoints};

use crate::app::commands::Command;
use crate::app::state::compare::{Choice, Side};
use crate::app::state::readouts::{Readout, signed_text};
use crate::app::state::text::plain;
use crate::app::view::Pieces;
use crate::app::view::palette::{COLOR_A, COLOR_B};
use crate::app::view::plots::{nice_axes, pv_plot};
use crate::sim::presets;

impl Side {
    /// The side's plot colour.
    pub fn color(self) -> Color32 {
        match self {
            Side::A => COLOR_A,
            Side::B => COLOR_B,
        }
    }
}

impl Pieces<'_> {
    /// The toolbar's "Compare" toggle.
    pub(crate) fn compare_button(&mut self, ui: &mut Ui) {
        let open = self.compare.is_some();
        if ui
            .selectable_label(open, "Compare")
            .on_hover_text("compare two scenarios of this model side by side, with a table and export")
            .clicked()
        {
            self.queue.push(if open { Command::CloseCompare } else { Command::OpenCompare });
        }
    }

    /// What the pickers offer: (choice, title).
    fn compare_choices(&mut self, model: &str) -> Vec<(Choice, String)> {
        let mut out = vec![(Choice::Current, "Current settings".to_string())];
        out.push((Choice::Scenario(presets::HEALTHY.into()), "Healthy".into()));
        out.extend(self.scenarios(model).iter().map(|s| (Choice::Scenario(s.name.clone()), plain(&s.title))));
        out
    }

    /// The comparison view (in place of the live plots).
    pub(crate) fn compare_view(&mut self, ui: &mut Ui) {
        let Some(model) = self.compare.as_ref().map(|c| c.model.clone()) else { return };
        let choices = self.compare_choices(&model);
        let unit = self.settings.pressure_unit;
        let stale = match (self.core.try_borrow(), &self.compare) {
            (Ok(core), Some(c)) => c.current_is_stale(&core),
            _ => false,
        };
        let mut commands = Vec::new();
        let Some(c) = &self.compare else { return };
        let top = ui.max_rect();
        ui.horizontal_wrapped(|ui| {
            ui.heading(format!("Compare · {model}"));
            ui.separator();
            for side in [Side::A, Side::B] {
                let s = c.side(side);
                ui.label(RichText::new(side.letter()).strong().color(side.color()));
                let shown = choices.iter().find(|(ch, _)| *ch == s.choice).map_or(s.title.clone(), |(_, t)| t.clone());
                egui::ComboBox::new(("compare_pick", side.letter()), "").selected_text(shown).show_ui(ui, |ui| {
                    for (choice, title) in &choices {
                        if ui.selectable_label(*choice == s.choice, title).clicked() {
                            commands.push(Command::SetCompareChoice { side, choice: choice.clone() });
                        }
                    }
                });
            }
            if ui.button("Swap A/B").on_hover_text("Δ is B - A").clicked() {
                commands.push(Command::SwapCompare);
            }
            ui.separator();
            if ui.button("Export CSV").on_hover_text("the table (and both PV loops) as CSV").clicked() {
                commands.push(Command::ExportCompareCsv);
            }
            if ui.button("Export PNG").on_hover_text("a picture of this comparison").clicked() {
                commands.push(Command::ExportComparePng);
            }
            if ui.button("Close").clicked() {
                commands.push(Command::CloseCompare);
            }
        });
        if stale {
            ui.horizontal(|ui| {
                ui.label(RichText::new("The running scenario changed since \"current\" was captured.").italics());
                if ui.button("Update current").clicked() {
                    for side in [Side::A, Side::B].into_iter().filter(|s| c.side(*s).choice == Choice::Current) {
                        commands.push(Command::SetCompareChoice { side, choice: Choice::Current });
                    }
                }
            });
        }
        ui.columns(2, |cols| {
            for (col, side) in cols.iter_mut().zip([Side::A, Side::B]) {
                let s = c.side(side);
                col.label(RichText::new(format!("{}: {}", side.letter(), s.title)).strong().color(side.color()));
                let short = one_line(&s.description, 150);
                col.label(short).on_hover_text(&s.description);
                let status = s.status_text();
                if s.error().is_some() {
                    col.colored_label(Color32::from_rgb(0xd0, 0x30, 0x30), status);
                } else if s.busy() {
                    col.horizontal(|ui| {
                        ui.spinner();
                        ui.small(status);
                    });
                } else {
                    col.small(status);
                }
            }
        });
        ui.separator();
        let (a, b) = (c.a.result(), c.b.result());
        let p_unit = unit.symbol();
        let width = ui.available_width();
        let height = ui.available_height();
        let table_width = (width * 0.5).clamp(340.0, 640.0);
        let plots_width = (width - table_width - 16.0).max(200.0);
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(plots_width);
                let n_pv = a.map_or(0, |r| r.pv.len()).max(b.map_or(0, |r| r.pv.len()));
                let pv_height = (height * 0.52).max(180.0);
                ui.horizontal(|ui| {
                    for k in 0..n_pv {
                        let chamber = a.or(b).and_then(|r| r.pv.get(k)).map_or("LV".to_string(), |c| c.label.clone());
                        // No legend: it would cover the loops; the coloured A/B
                        // headings above name the scenarios.
                        let width = plots_width / n_pv as f32 - 6.0;
                        pv_plot(("compare_pv", k), width, pv_height, format!("{chamber} pressure [{p_unit}]")).show(
                            ui,
                            |plot| {
                                for (side, r) in [(Side::A, a), (Side::B, b)] {
                                    let Some(curve) = r.and_then(|r| r.pv.get(k)) else { continue };
                                    let name = format!("{}: {}", side.letter(), c.side(side).title);
                                    plot.line(
                                        Line::new(name, PlotPoints::Borrowed(&curve.points))
                                            .color(side.color())
                                            .width(3.0),
                                    );
                                }
                            },
                        );
                    }
                });
                if n_pv == 0 && a.is_some() {
                    ui.label("This model has no ventricle: no pressure–volume loop.");
                }
                // A caption instead of a legend (which would cover the curves).
                let traces = a.or(b).map(|r| r.pressures.as_slice()).unwrap_or(&[]);
                ui.horizontal_wrapped(|ui| {
                    ui.label("Over one beat:");
                    if let Some((first, rest)) = traces.split_first() {
                        ui.label(RichText::new(format!("solid = {}", first.label)).strong());
                        if !rest.is_empty() {
                            let names: Vec<&str> = rest.iter().map(|c| c.label.as_str()).collect();
                            ui.label(RichText::new(format!("dashed = {}", names.join(", "))).strong());
                        }
                    }
                    ui.label("·");
                    ui.label(RichText::new("A").strong().color(Side::A.color()));
                    ui.label(RichText::new("B").strong().color(Side::B.color()));
                });
                nice_axes(Plot::new("compare_pressure"))
                    .height((ui.available_height() - 8.0).max(140.0))
                    .x_axis_label("time from the beat's start [s]")
                    .y_axis_label(format!("pressure [{p_unit}]"))
                    .include_x(0.0)
                    .include_y(0.0)
                    .show(ui, |plot| {
                        for (side, r) in [(Side::A, a), (Side::B, b)] {
                            let Some(r) = r else { continue };
                            for (k, curve) in r.pressures.iter().enumerate() {
                                let style = if k == 0 { LineStyle::Solid } else { LineStyle::dashed_loose() };
                                plot.line(
                                    Line::new(
                                        if k == 0 {
                                            format!("{}: {}", side.letter(), curve.label)
                                        } else {
                                            format!("{}: {} (dashed)", side.letter(), curve.label)
                                        },
                                        PlotPoints::Borrowed(&curve.points),
                                    )
                                    .color(side.color())
                                    .style(style)
                                    .width(if k == 0 { 3.0 } else { 2.0 }),
                                );
                            }
                        }
                    });
            });
            ui.vertical(|ui| {
                ui.set_width(table_width);
                egui::ScrollArea::both().id_salt("compare_table").auto_shrink([false, false]).show(ui, |ui| {
                    compare_table(ui, &c.rows(unit), c.busy());
                });
            });
        });
        let shown = egui::Rect::from_min_max(top.min, ui.min_rect().max.max(top.min));
        if let Some(c) = &mut self.compare {
            c.shown_rect = Some(shown);
        }
        self.queue.extend(commands);
    }
}

/// The read-out table: read-out | unit | A | B | Δ (B - A) | Δ %.
fn compare_table(ui: &mut Ui, rows: &[Readout], busy: bool) {
    if rows.is_empty() {
        ui.label(if busy { "computing both steady states…" } else { "no table: a side could not be computed" });
        return;
    }
    egui::Grid::new("compare_table_grid").striped(true).num_columns(6).spacing([8.0, 6.0]).show(ui, |ui| {
        for (text, color) in [
            ("read-out", None),
            ("unit", None),
            ("A", Some(COLOR_A)),
            ("B", Some(COLOR_B)),
            ("Δ (B-A)", None),
            ("Δ %", None),
        ] {
            let t = RichText::new(text).strong();
            ui.label(color.map_or(t.clone(), |c| t.color(c)));
        }
        ui.end_row();
        for r in rows {
            ui.label(RichText::new(r.label).strong());
            ui.label(r.unit);
            let side = |v: Option<f64>| Readout { value: v, ..r.clone() }.value_text();
            ui.label(RichText::new(side(r.baseline)).monospace());
            ui.label(RichText::new(r.value_text()).monospace());
            let decimals = if r.points { r.decimals + 1 } else { r.decimals };
            let signed = r.delta.map_or("—".to_string(), |d| signed_text(d, decimals));
            let signed = if r.points && r.delta.is_some() { format!("{signed} pts") } else { signed };
            ui.label(RichText::new(signed).monospace());
            let pct = r.percent.map_or("—".to_string(), |p| format!("{} %", signed_text(p, 1)));
            // Large changes stand out on a projector.
            let big = r.percent.is_some_and(|p| p.abs() >= 10.0);
            let pct = RichText::new(pct).monospace();
            ui.label(if big { pct.strong() } else { pct });
            ui.end_row();
        }
    });
}

/// The first `max` characters of a text on one line (… when cut).
fn one_line(text: &str, max: usize) -> String {
    let flat: String = text.split_whitespace().collect::<Vec<_>>().join(" ");
    if flat.chars().count() <= max {
        return flat;
    }
    let mut cut: String = flat.chars().take(max).collect();
    if let Some(i) = cut.rfind(' ') {
        cut.truncate(i);
    }
    format!("{cut} …")
}
