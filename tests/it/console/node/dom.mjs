// A minimal DOM for rendering console pages in Node (tests/it/console/node.rs): elements with
// attributes, children, text and `dataset`; enough for the console's `h`/`s` helpers and its
// pages, nothing more. `summary(node)` gives the tree as plain JSON.

class Node {
  constructor() {
    this.childNodes = [];
    this.parentNode = null;
  }
  append(...children) {
    for (const c of children) {
      const n = c instanceof Node ? c : new Text(String(c));
      if (n.parentNode) n.remove();
      n.parentNode = this;
      this.childNodes.push(n);
    }
  }
  prepend(...children) {
    const old = this.childNodes;
    this.childNodes = [];
    this.append(...children);
    this.childNodes.push(...old);
  }
  replaceChildren(...children) {
    for (const c of this.childNodes) c.parentNode = null;
    this.childNodes = [];
    this.append(...children);
  }
  remove() {
    if (!this.parentNode) return;
    const siblings = this.parentNode.childNodes;
    siblings.splice(siblings.indexOf(this), 1);
    this.parentNode = null;
  }
  get lastChild() {
    return this.childNodes[this.childNodes.length - 1] ?? null;
  }
  get firstChild() {
    return this.childNodes[0] ?? null;
  }
  get textContent() {
    return this.childNodes.map((c) => c.textContent).join("");
  }
  set textContent(t) {
    this.replaceChildren(String(t));
  }
}

class Text extends Node {
  constructor(data) {
    super();
    this.data = data;
  }
  get textContent() {
    return this.data;
  }
}

class Element extends Node {
  constructor(tag, namespace) {
    super();
    this.tagName = tag;
    this.namespaceURI = namespace;
    this.attributes = {};
    this.dataset = {};
    this.listeners = {};
  }
  setAttribute(name, value) {
    this.attributes[name] = String(value);
  }
  getAttribute(name) {
    return this.attributes[name] ?? null;
  }
  addEventListener(type, f) {
    (this.listeners[type] ||= []).push(f);
  }
  focus() {}
}

export function install() {
  globalThis.Node = Node;
  globalThis.document = {
    title: "",
    createElement: (tag) => new Element(tag, "http://www.w3.org/1999/xhtml"),
    createElementNS: (ns, tag) => new Element(tag, ns),
    createTextNode: (t) => new Text(t),
    body: new Element("body"),
  };
  globalThis.window = globalThis;
}

/** The tree under `node`: elements as {tag, attrs, dataset, children}, text as strings. */
export function summary(node) {
  if (node instanceof Text) return node.data;
  return {
    tag: node.tagName,
    attrs: node.attributes,
    dataset: node.dataset,
    children: node.childNodes.map(summary),
  };
}
