// Rovers, their tracks and planned routes as OpenLayers vector layers, in map metres.
import Feature from 'ol/Feature.js';
import LineString from 'ol/geom/LineString.js';
import Point from 'ol/geom/Point.js';
import VectorLayer from 'ol/layer/Vector.js';
import VectorSource from 'ol/source/Vector.js';
import { Circle, Fill, Stroke, Style, Text } from 'ol/style.js';

import { classColour } from './colours.js';

const ROUTE_COLOURS = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#e377c2',
  '#8c564b', '#bcbd22', '#7f7f7f', '#393b79', '#637939', '#8c6d31', '#843c39', '#7b4173', '#3182bd'];
export const routeColour = (i) => ROUTE_COLOURS[i % ROUTE_COLOURS.length];
const MAX_TRACK = 512;  // positions drawn per rover

export class RoverLayer {
  constructor() {
    this.source = new VectorSource();
    this.layer = new VectorLayer({ source: this.source, zIndex: 10 });
    this.rovers = new Map();  // id -> RoverState (JSON)
    this.classes = [];
  }

  // A FleetUpdate with track increments: a rover's new positions continue the track held
  // when they start right after it, else they replace it.
  update(fleet) {
    for (const rover of fleet.rovers) {
      const held = this.rovers.get(rover.rover_id);
      const first = Number(rover.track_first_window);
      const points = rover.track.map((p) => [p.x_m, p.y_m]);
      let track = points;
      if (held && first === held.nextWindow) track = held.track.concat(points).slice(-MAX_TRACK);
      else if (held && points.length === 0) track = held.track;
      this.rovers.set(rover.rover_id, { ...rover, track, nextWindow: first + points.length });
    }
    if (this.redrawPending) return;
    this.redrawPending = true;
    requestAnimationFrame(() => {
      this.redrawPending = false;
      this.draw();
    });
  }

  draw() {
    this.source.clear();
    const features = [];
    for (const rover of this.rovers.values()) {
      const { track } = rover;
      if (track.length === 0) continue;
      const latest = rover.latest || {};
      const cls = latest.predicted_class ?? 0;
      const rgb = classColour(cls);
      if (track.length > 1) {
        const line = new Feature(new LineString(track));
        line.setStyle(new Style({ stroke: new Stroke({ color: 'rgba(20,20,20,0.75)', width: 2.5 }) }));
        features.push(line);
      }
      const dot = new Feature(new Point(track[track.length - 1]));
      dot.setStyle(new Style({
        image: new Circle({
          radius: 7,
          fill: new Fill({ color: `rgb(${rgb.join(',')})` }),
          stroke: new Stroke({ color: rover.streaming ? '#ffffff' : '#777777', width: 2.5 }),
        }),
        text: new Text({ text: rover.rover_id, offsetY: -15, font: '12px sans-serif',
          fill: new Fill({ color: '#111' }), stroke: new Stroke({ color: '#fff', width: 3 }) }),
      }));
      features.push(dot);
    }
    this.source.addFeatures(features);
  }
}

export class RouteLayer {
  constructor() {
    this.source = new VectorSource();
    this.layer = new VectorLayer({ source: this.source, zIndex: 20 });
  }

  showEnds(start, goal) {
    this.source.clear();
    for (const [p, label] of [[start, 'start'], [goal, 'goal']]) {
      if (!p) continue;
      const f = new Feature(new Point(p));
      f.setStyle(new Style({
        image: new Circle({ radius: 6, fill: new Fill({ color: label === 'start' ? '#2ca02c' : '#d62728' }),
          stroke: new Stroke({ color: '#fff', width: 2 }) }),
        text: new Text({ text: label, offsetY: 14, font: 'bold 12px sans-serif',
          fill: new Fill({ color: '#111' }), stroke: new Stroke({ color: '#fff', width: 3 }) }),
      }));
      this.source.addFeature(f);
    }
  }

  showRoutes(routes, start, goal) {
    this.showEnds(start, goal);
    routes.forEach((route, i) => {
      const line = new Feature(new LineString(route.waypoints.map((w) => [w.x_m, w.y_m])));
      line.set('route', i);
      line.setStyle(new Style({ stroke: new Stroke({ color: routeColour(i), width: 3.5 }) }));
      this.source.addFeature(line);
    });
  }
}
