// HaemoLab's documentation viewer (docs.html): shows a Markdown page of docs/ as HTML.
//
// The address says which page: docs.html#models/six.md, or with a heading
// docs.html#scenarios.md#aortic-stenosis. Pages are fetched from docs/ beside this file, so
// the viewer works wherever dist/ is served, offline too once visited (the service worker
// caches what it fetches). Response.text() decodes UTF-8 whatever the server's headers say,
// which a Markdown file opened directly would not get from every host.
//
// The renderer covers the Markdown the docs use — headings, paragraphs, lists (with blocks
// inside items), fenced code, tables, images, links, code spans, bold and italics — and
// builds every node with DOM calls (no innerHTML), so no text of a page runs as code.
// Links between pages stay in the viewer; heading ids follow the code forges' rule
// (lower case, punctuation dropped, spaces to hyphens), so the same anchors work on both.

const page = document.getElementById("docs_page");

/** CSP violations seen by this page (the end-to-end test reads them). */
window.docsCspViolations = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.docsCspViolations.push(`${e.violatedDirective}: ${e.blockedURI || "inline"}`);
});
const source = document.getElementById("docs_source");

/** The page (a path under docs/, "../X.md" for the repository's top-level files) and anchor. */
function target() {
  const hash = decodeURIComponent(location.hash.replace(/^#/, ""));
  const [path, anchor] = hash.split("#");
  return { path: normalise(path || "README.md"), anchor: anchor || "" };
}

/** Resolves "." and ".." in a path relative to docs/; null if it climbs above the site. */
function normalise(path) {
  const out = [];
  for (const part of path.split("/")) {
    if (part === "" || part === ".") continue;
    if (part === "..") {
      if (out.length === 0 || out[out.length - 1] === "..") out.push("..");
      else out.pop();
    } else out.push(part);
  }
  if (out.filter((p) => p === "..").length > 1) return null;
  // A top-level file's link back into docs/ ("../docs/x.md") is the page "x.md".
  if (out[0] === ".." && out[1] === "docs") out.splice(0, 2);
  return out.join("/");
}

function dirOf(path) {
  const i = path.lastIndexOf("/");
  return i < 0 ? "" : path.slice(0, i + 1);
}

/** Heading id as code forges make it: lower case, punctuation dropped, spaces to hyphens. */
function slug(text) {
  return text.toLowerCase().replace(/[^\p{L}\p{N}\s_-]/gu, "").trim().replace(/\s/g, "-");
}

function el(tag, ...children) {
  const node = document.createElement(tag);
  for (const c of children) node.append(c);
  return node;
}

/** Where a link of the current page leads: another page in the viewer, a file, or the web. */
function resolveHref(href, current) {
  if (/^https?:\/\//.test(href)) return { href, external: true };
  if (/^[a-z][a-z0-9+.-]*:/i.test(href)) return null; // no javascript:, data:, …
  if (href.startsWith("#")) return { href: `#${current}${href}` };
  const [path, anchor] = href.split("#");
  const resolved = normalise(dirOf(current) + path);
  if (resolved === null) return null;
  if (resolved.endsWith(".md")) return { href: `#${resolved}${anchor ? `#${anchor}` : ""}` };
  return { href: `docs/${resolved}` };
}

/** Inline Markdown: code spans, images, links, bold, italics. */
function inline(text, current) {
  const out = [];
  const pattern = /(`+)([\s\S]*?)\1|!\[([^\]]*)\]\(([^)\s]*)\)|\[([^\]]+)\]\(([^)\s]*)\)|\*\*([^*]+)\*\*|\*([^*\s][^*]*)\*/g;
  let last = 0;
  for (const m of text.matchAll(pattern)) {
    if (m.index > last) out.push(text.slice(last, m.index));
    if (m[1]) out.push(el("code", m[2]));
    else if (m[4] !== undefined) out.push(image(m[3], m[4], current));
    else if (m[6] !== undefined) {
      const link = resolveHref(m[6], current);
      if (link) {
        const a = el("a", ...inline(m[5], current));
        a.href = link.href;
        if (link.external) a.rel = "noopener";
        out.push(a);
      } else out.push(...inline(m[5], current));
    } else if (m[7]) out.push(el("strong", ...inline(m[7], current)));
    else if (m[8]) out.push(el("em", ...inline(m[8], current)));
    last = m.index + m[0].length;
  }
  if (last < text.length) out.push(text.slice(last));
  return out;
}

/** A picture; where the site does not ship it, its description in its place. */
function image(alt, src, current) {
  const link = resolveHref(src, current);
  const caption = el("em", `[picture: ${alt}]`);
  if (!link || link.external) return caption;
  const img = el("img");
  img.alt = alt;
  img.src = link.href;
  img.addEventListener("error", () => img.replaceWith(caption));
  return img;
}

function cells(line) {
  return line.trim().replace(/^\|/, "").replace(/\|$/, "").split("|").map((c) => c.trim());
}

/** Block Markdown of `lines` into `parent`. */
function blocks(lines, parent, current) {
  let i = 0;
  const isBlank = (l) => l.trim() === "";
  while (i < lines.length) {
    const line = lines[i];
    if (isBlank(line) || line.trim().startsWith("<!--")) {
      i++;
      continue;
    }
    const fence = line.match(/^(\s*)```/);
    if (fence) {
      const body = [];
      i++;
      while (i < lines.length && !/^\s*```/.test(lines[i])) body.push(lines[i++].slice(fence[1].length));
      i++;
      parent.append(el("pre", el("code", body.join("\n"))));
      continue;
    }
    const heading = line.match(/^(#{1,6})\s+(.*)$/);
    if (heading) {
      const h = el(`h${heading[1].length}`, ...inline(heading[2], current));
      h.id = slug(h.textContent);
      parent.append(h);
      i++;
      continue;
    }
    if (line.trim().startsWith("|") && i + 1 < lines.length && /^\s*\|[\s:|-]+\|\s*$/.test(lines[i + 1])) {
      const table = el("table");
      const head = el("tr", ...cells(line).map((c) => el("th", ...inline(c, current))));
      table.append(el("thead", head));
      const align = cells(lines[i + 1]).map((c) => (c.endsWith(":") ? (c.startsWith(":") ? "center" : "right") : ""));
      const body = el("tbody");
      i += 2;
      while (i < lines.length && lines[i].trim().startsWith("|")) {
        const row = el("tr");
        cells(lines[i]).forEach((c, k) => {
          const td = el("td", ...inline(c, current));
          if (align[k]) td.style.textAlign = align[k];
          row.append(td);
        });
        body.append(row);
        i++;
      }
      table.append(body);
      parent.append(el("div", table));
      parent.lastChild.className = "table";
      continue;
    }
    const item = line.match(/^(\s*)([-*]|\d+\.)\s+(.*)$/);
    if (item) {
      const ordered = /\d/.test(item[2]);
      const list = el(ordered ? "ol" : "ul");
      const indent = item[1].length;
      while (i < lines.length) {
        const m = lines[i].match(/^(\s*)([-*]|\d+\.)\s+(.*)$/);
        if (!m || m[1].length !== indent || /\d/.test(m[2]) !== ordered) break;
        const content = [m[3]];
        const inner = indent + m[2].length + 1;
        i++;
        // The item goes on while lines are indented under it (blank lines inside included).
        while (i < lines.length) {
          const l = lines[i];
          const lead = l.length - l.trimStart().length;
          if (isBlank(l)) {
            const next = lines.slice(i + 1).find((x) => !isBlank(x));
            if (next === undefined || next.length - next.trimStart().length < inner) break;
            content.push("");
          } else if (lead >= inner || (lead > indent && !/^\s*([-*]|\d+\.)\s/.test(l))) {
            content.push(l.slice(Math.min(lead, inner)));
          } else break;
          i++;
        }
        const li = el("li");
        blocks(content, li, current);
        // A one-paragraph item needs no <p> around its text.
        if (li.childNodes.length === 1 && li.firstChild.tagName === "P") li.firstChild.replaceWith(...li.firstChild.childNodes);
        list.append(li);
        while (i < lines.length && isBlank(lines[i])) {
          const next = lines.slice(i).find((x) => !isBlank(x));
          if (!next || !next.match(/^(\s*)([-*]|\d+\.)\s+/) || next.length - next.trimStart().length !== indent) break;
          i++;
        }
      }
      parent.append(list);
      continue;
    }
    // A paragraph: up to a blank line or the start of another block.
    const para = [];
    while (
      i < lines.length &&
      !isBlank(lines[i]) &&
      !/^(#{1,6}\s|\s*```|\s*([-*]|\d+\.)\s|\s*\|)/.test(lines[i]) &&
      !lines[i].trim().startsWith("<!--")
    ) {
      para.push(lines[i].trim());
      i++;
    }
    if (para.length === 0) {
      // A line no rule took (for example a lone "|"): show it as text.
      para.push(lines[i].trim());
      i++;
    }
    parent.append(el("p", ...inline(para.join("\n"), current)));
  }
}

async function show() {
  const { path, anchor } = target();
  page.replaceChildren(el("p", "Loading…"));
  if (path === null || !path.endsWith(".md")) {
    page.replaceChildren(el("p", "There is no such page in the documentation."));
    return;
  }
  const url = `docs/${path}`;
  source.href = url;
  try {
    const response = await fetch(url);
    if (!response.ok) throw new Error(`${response.status} ${response.statusText}`);
    const text = await response.text();
    const fragment = document.createDocumentFragment();
    blocks(text.replace(/\r\n?/g, "\n").split("\n"), fragment, path);
    page.replaceChildren(fragment);
    const title = page.querySelector("h1");
    document.title = title ? `${title.textContent} · HaemoLab` : "HaemoLab documentation";
    const at = anchor ? document.getElementById(anchor) : null;
    if (at) at.scrollIntoView();
    else window.scrollTo(0, 0);
  } catch (e) {
    page.replaceChildren(el("p", `The page ${path} could not be loaded (${e.message}).`));
  }
}

window.addEventListener("hashchange", show);
show();
